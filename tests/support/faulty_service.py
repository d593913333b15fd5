"""A solid service whose participant, once asked to advance past SPHFSI_TEST_HANG_AFTER seconds, computes without
end inside that advance (a busy loop: the interpreter keeps running, so heartbeats are still answered). For the
liveness tests: `python tests/support/faulty_service.py --endpoint tcp://127.0.0.1:PORT [serve options]`."""
import os
import sys

from sphfsi.core.protocol import service

HANG_AFTER = float(os.environ.get("SPHFSI_TEST_HANG_AFTER", "inf"))

if __name__ == "__main__":
    service.prepare_process()
    from sphfsi.solid_service.participant import SolidParticipant

    class HangingSolid(SolidParticipant):
        def advance(self, t):
            if t > HANG_AFTER:
                while True:   # busy, never done
                    pass
            return super().advance(t)

    sys.exit(service.main("solid", HangingSolid))
