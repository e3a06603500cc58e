"""certificate.leaves.npz stores the leaves as bisection paths of the domain (1-2 bytes per axis
instead of 16) and reads them back bit for bit; leaves that are not bisections are stored as
float64, never rounded to a nearby path."""

from __future__ import annotations

import io

import casadi as ca
import numpy as np

from lyapcert.verify import CertificateReport, certify
from lyapcert.verify.boxproof.report import INLINE_LEAVES, sidecar_path


def undecided_report():
    x = ca.SX.sym("x", 3)
    V = ca.Function("V", [x], [x[0] * x[0] + 0.1 * x[1] * x[1] * x[2] * x[2]])
    return certify(V, domain=([-1.0, -2.0, -0.7], [1.3, 2.0, 0.9]), max_boxes=8000, samples_per_box=0)


def stored(path):
    with np.load(sidecar_path(path)) as z:
        return {k: z[k] for k in z.files}


def test_the_sidecar_stores_paths_and_reads_the_leaves_back_exactly(tmp_path):
    rep = undecided_report()
    assert rep.boxes["leaves"] > INLINE_LEAVES
    path = rep.save_json(tmp_path / "certificate.json")
    arrays = stored(path)
    assert "paths" in arrays and "lo" not in arrays and arrays["paths"].dtype.itemsize <= 2
    back = CertificateReport.load(path)
    for k in ("lo", "hi", "status", "depth", "proved"):
        assert np.array_equal(back.leaves[k], rep.leaves[k]), k
    floats = io.BytesIO()
    np.savez_compressed(floats, lo=rep.leaves["lo"], hi=rep.leaves["hi"])
    assert sidecar_path(path).stat().st_size < len(floats.getvalue()) / 2


def test_a_leaf_off_the_bisections_is_stored_as_float64_not_as_a_nearby_path(tmp_path):
    """Planted: one leaf's corner one ulp inside (a box the search did not make). A path for it
    would read back as the bisection's box, one ulp wider than this leaf; it must come back as is."""
    rep = undecided_report()
    i = int(np.flatnonzero(rep.leaves["hi"][:, 0] < 1.3)[0])
    rep.leaves["hi"][i, 0] = np.nextafter(rep.leaves["hi"][i, 0], -np.inf)
    path = rep.save_json(tmp_path / "certificate.json")
    assert "lo" in stored(path) and "paths" not in stored(path)
    back = CertificateReport.load(path)
    assert np.array_equal(back.leaves["hi"], rep.leaves["hi"]) and np.array_equal(back.leaves["lo"], rep.leaves["lo"])
