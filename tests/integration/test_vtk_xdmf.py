"""The XDMF/HDF5 output read back by VTK's own XDMF reader (vtkXdmfReader, what ParaView's "XDMF Reader" is):
its time steps, one block per particle set, the points and the point fields, equal to what sphfsi.open_run
reads from result.h5. (vtk is a test dependency: pip install -e '.[test]'.)"""
import numpy as np
import pytest

import sphfsi

xdmf2 = pytest.importorskip("vtkmodules.vtkIOXdmf2", reason="the vtk wheel is a test dependency (.[test])")
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402
from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline  # noqa: E402

from support.paths import GATE  # noqa: E402


@pytest.fixture(scope="module")
def gate_run(tmp_path_factory):
    """The coarse coupled gate over two frames: a fluid, its walls, the structure and the solid."""
    case = sphfsi.load_case(GATE, {"numerics.dx": 0.0025, "case.end_time": 0.004, "output.interval": 0.002})
    return sphfsi.run(case, out=tmp_path_factory.mktemp("vtk") / "gate", transport="inprocess", plots=False)


def _read(path, t):
    reader = xdmf2.vtkXdmfReader()
    reader.SetFileName(str(path))
    reader.UpdateInformation()
    steps = reader.GetOutputInformation(0).Get(vtkStreamingDemandDrivenPipeline.TIME_STEPS())
    reader.UpdateTimeStep(t)
    return steps, reader.GetOutputDataObject(0)


def _blocks(data) -> dict:
    """{block name: dataset} of a multiblock output (the reader may append [k] to a name)."""
    out = {}
    for i in range(data.GetNumberOfBlocks()):
        name = data.GetMetaData(i).Get(data.NAME()) if data.HasMetaData(i) else f"block{i}"
        out[name.split("[")[0]] = data.GetBlock(i)
    return out


def test_vtk_reads_every_frame_time(gate_run):
    steps, _ = _read(gate_run.dir / "result.xdmf", 0.0)
    np.testing.assert_allclose(steps, gate_run.frame_times, rtol=0, atol=1e-12)
    assert len(steps) == 3


@pytest.mark.parametrize("index", [0, -1])
def test_vtk_reads_each_particle_set_as_a_block_with_its_points_and_fields(gate_run, index):
    t = float(gate_run.frame_times[index])
    frame = gate_run.frame(index)
    _, data = _read(gate_run.dir / "result.xdmf", t)
    blocks = _blocks(data)
    assert set(blocks) == set(frame) == {"fluid", "solid", "structure", "tank", "upper_wall"}
    for name, fields in frame.items():
        block = blocks[name]
        points = vtk_to_numpy(block.GetPoints().GetData())
        assert points.shape == (len(fields["position"]), 3)
        np.testing.assert_array_equal(points[:, :2], fields["position"])
        np.testing.assert_array_equal(points[:, 2], 0.0)
        point_data = block.GetPointData()
        velocity = vtk_to_numpy(point_data.GetArray("velocity"))
        np.testing.assert_array_equal(velocity[:, :2], fields["velocity"])
        for scalar in ("pressure", "jacobian"):
            if scalar in fields:
                np.testing.assert_array_equal(vtk_to_numpy(point_data.GetArray(scalar)), fields[scalar])
    stress_xy = vtk_to_numpy(blocks["solid"].GetPointData().GetArray("stress_xy"))
    np.testing.assert_array_equal(stress_xy, frame["solid"]["stress"][:, 0, 1])
    if index == -1:   # the water has moved by the last frame: the reader gave that frame, not the first again
        first = vtk_to_numpy(_blocks(_read(gate_run.dir / "result.xdmf", 0.0)[1])["fluid"].GetPoints().GetData())
        assert np.abs(first[:, :2] - frame["fluid"]["position"]).max() > 0
