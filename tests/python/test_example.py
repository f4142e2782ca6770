"""examples/python/run_take.py: under 20 lines, runs, and prints the numbers `avatarposer run`
prints for the take with the same engine options (--floor off, the Engine's default)."""

import re
import subprocess
import sys
import tempfile
import unittest

from aptest import SOURCE, TAKE, run_take

EXAMPLE = SOURCE / "examples" / "python" / "run_take.py"


class ExampleTest(unittest.TestCase):
    def test_run_take(self):
        self.assertLess(len(EXAMPLE.read_text().splitlines()), 20)
        with tempfile.TemporaryDirectory() as d:
            p = subprocess.run([sys.executable, str(EXAMPLE), TAKE], capture_output=True, text=True, cwd=d)
            self.assertEqual(p.returncode, 0, p.stderr)
            with open(f"{d}/body.glb", "rb") as f:
                self.assertEqual(f.read(4), b"glTF")
        ours = re.search(r"(\d+) frames: MPJPE (\S+) cm, MPJRE (\S+) deg, hands (\S+) cm, lower body (\S+) cm, jitter (\S+)", p.stdout)
        self.assertIsNotNone(ours, p.stdout)
        out, _, _ = run_take("--floor", "off")
        theirs = re.search(r"\((\d+) frames\): MPJPE (\S+) cm, MPJRE (\S+) deg, .* hands (\S+) cm, lower body (\S+) cm, jitter (\S+) ", out)
        self.assertIsNotNone(theirs, out)
        self.assertEqual(ours.groups(), theirs.groups())


if __name__ == "__main__":
    unittest.main()
