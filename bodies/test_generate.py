#!/usr/bin/env python3
"""Regenerates the small committed tables (bodies/test-*) from their recorded seed, samples and
parameters and compares them with the committed files: every p within the recorded Monte Carlo
tolerance, the truth and the topology identical. Exit status non-zero on a mismatch.

    python3 bodies/test_generate.py

Needs the packages of bodies/requirements.txt. Without them it fails when CI is set (true, 1) and otherwise
skips (exit 0) with the reason printed. Uses the interpreter it runs under; set BODIES_PYTHON to
run the generator under another one (e.g. /work/venv-bodies/bin/python).
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import tempfile
import tomllib
import unittest

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

CASES = ["test-humanoid-3x3", "test-icub-3x3"]


def python() -> str:
    return os.environ.get("BODIES_PYTHON", sys.executable)


def in_ci() -> bool:
    """CI sets CI (GitHub and GitLab to "true", .ci/run to "1"); "", "0" and "false" are not CI."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def have_packages() -> str | None:
    code = "import mujoco, numpy, icub_models, importlib.util; assert importlib.util.find_spec('gymnasium')"
    r = subprocess.run([python(), "-c", code], capture_output=True, text=True)
    return None if r.returncode == 0 else (r.stderr.strip().splitlines() or ["import failed"])[-1]


def regenerate(case: str, out: pathlib.Path) -> dict:
    body = tomllib.loads((HERE / case / "body.toml").read_text())
    prov = body["provenance"]
    cmd = [python(), str(HERE / "generate.py"), prov["robot"], "--out", str(out), "--name", body["name"],
           "--seed", str(prov["seed"]), "--samples", str(prov["samples"])]
    for k, v in prov["params"].items():
        cmd += ["--param", f"{k}={v}"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise AssertionError(f"{case}: generate.py failed: {r.stderr.strip()}")
    return body


class Regenerate(unittest.TestCase):
    def test_small_tables_match_the_committed_ones(self):
        import numpy as np

        from stats import read_events

        for case in CASES:
            with self.subTest(case=case), tempfile.TemporaryDirectory() as tmp:
                out = pathlib.Path(tmp) / case
                body = regenerate(case, out)
                tol = float(body["provenance"]["tolerance"])
                a_ij, a_none = read_events(HERE / case / "events.csv")
                b_ij, b_none = read_events(out / "events.csv")
                self.assertEqual(a_ij.shape, b_ij.shape, f"{case}: table shape changed")
                diff = max(np.abs(a_ij - b_ij).max(), np.abs(a_none - b_none).max())
                self.assertLessEqual(diff, tol, f"{case}: max |dp| = {diff:.3e} exceeds the recorded tolerance {tol:.3e}")
                for t in ("truth.csv", "truth_geometric.csv"):
                    self.assertEqual((HERE / case / t).read_text(), (out / t).read_text(), f"{case}: {t} changed")
                new = tomllib.loads((out / "body.toml").read_text())
                self.assertEqual(body["topology"], new["topology"], f"{case}: topology changed")
                self.assertEqual(body["provenance"]["model_sha256"], new["provenance"]["model_sha256"],
                                 f"{case}: the model file changed (another package version?)")
                s = a_ij.sum() + a_none.sum()
                self.assertAlmostEqual(s, 1.0, delta=1e-9, msg=f"{case}: committed table does not sum to 1")

    def test_committed_tables_meet_the_contract(self):
        """What the engine's reader checks: p in [0, 1], a sum of at most 1, every row there,
        every true pair's nodes co-occurring, the grids matching the node counts."""
        import numpy as np

        from stats import read_events, read_truth

        folders = sorted(d for d in HERE.iterdir() if (d / "body.toml").is_file())
        self.assertTrue(folders, "no committed table body under bodies/")
        for d in folders:
            with self.subTest(body=d.name):
                body = tomllib.loads((d / "body.toml").read_text())
                self.assertEqual(body["format"], "crossanchor-table-body/1")
                nt, no = body["nt"], body["no"]
                lines = (d / body["events"]).read_text().splitlines()
                self.assertEqual(lines[0], "i,j,p")
                self.assertEqual(len(lines) - 1, nt * (no + 1), f"{d.name}: one row per (i, j) and (i, -1)")
                pij, pnone = read_events(d / body["events"])
                self.assertEqual(pij.shape, (nt, no))
                self.assertTrue(((pij >= 0) & (pij <= 1)).all() and ((pnone >= 0) & (pnone <= 1)).all())
                self.assertLessEqual(pij.sum() + pnone.sum(), 1 + 1e-9)
                truth = read_truth(d / body["truth"], nt, no)
                for i, j in zip(*np.nonzero(truth)):
                    self.assertGreater(pij[i].sum(), 0, f"{d.name}: t-node {i} is paired but never co-occurs")
                    self.assertGreater(pij[:, j].sum(), 0, f"{d.name}: o-node {j} is paired but never co-occurs")
                for layer, n in (("t", nt), ("o", no)):
                    r, c = body["topology"][layer]["grid"]
                    self.assertEqual(r * c, n, f"{d.name}: topology.{layer}")

    def test_touches_occlude_their_own_line_of_sight(self):
        for robot in ("humanoid", "icub"):
            with self.subTest(robot=robot):
                r = subprocess.run([python(), str(HERE / "generate.py"), "--check", robot], capture_output=True, text=True)
                self.assertEqual(r.returncode, 0, r.stdout + r.stderr)

    def test_rust_float_format(self):
        from generate import rust_e

        for x, s in [(0.0, "0e0"), (1.0, "1e0"), (0.0015, "1.5e-3"), (123.0, "1.23e2"), (0.1 + 0.2, "3.0000000000000004e-1")]:
            self.assertEqual(rust_e(x), s)
            self.assertEqual(float(rust_e(x)), x)


if __name__ == "__main__":
    why = have_packages()
    if why is not None:
        if in_ci():
            print(f"bodies/test_generate.py: FAILED: the generator's packages are missing ({why}); "
                  "install them with pip install -r bodies/requirements.txt", file=sys.stderr)
            sys.exit(1)
        print(f"bodies/test_generate.py: skipped: the generator's packages are missing ({why}); "
              "pip install -r bodies/requirements.txt to run it")
        sys.exit(0)
    prog = unittest.main(exit=False, verbosity=2)
    sys.exit(0 if prog.result.wasSuccessful() else 1)
