import argparse
import json

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse import csgraph

from modalparts.errors import InputError
from modalparts.evaluation import evaluate as evaluate_cli
from modalparts.evaluation.metrics import (
    MEASURES,
    average_radius,
    consistency_error,
    cut_discrepancy,
    cut_vertices,
    evaluate,
    face_areas,
    hamming_distance,
    leave_one_out,
    rand_distance,
)

from shapes import capsule_chain


def strip(xs=(0, 1, 2, 3, 4)):
    """A planar strip of quads [x_i, x_i+1] x [0, 1], two triangles each; face 2i, 2i+1 in quad i."""
    n = len(xs)
    v = np.array([[x, 0.0, 0.0] for x in xs] + [[x, 1.0, 0.0] for x in xs])
    b, t = np.arange(n), np.arange(n) + n
    f = []
    for i in range(n - 1):
        f += [[b[i], b[i + 1], t[i + 1]], [b[i], t[i + 1], t[i]]]
    return v, np.array(f)


def per_quad(labels):
    return np.repeat(labels, 2)


# strip of 4 unit quads, 8 faces of area 1/2
A = per_quad([0, 0, 1, 1])  # cut at x = 2
B = per_quad([0, 1, 1, 1])  # cut at x = 1


# ---------------------------------------------------------------------------------------------------------------------
# Rand index


def test_hand_made_cases():
    assert rand_distance([0, 0, 1, 1], [5, 5, 7, 7]) == 0.0
    # together in a: pairs 01, 23; in b: 01, 02, 12 -> they disagree on 02, 12, 23: 3 of 6
    a, b = [0, 0, 1, 1], [0, 0, 0, 1]
    assert rand_distance(a, b) == pytest.approx(0.5)
    assert rand_distance(np.zeros(10), np.arange(10)) == 1.0


def test_relabelling_invariance():
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, 5, 300), rng.integers(0, 4, 300)
    perm = rng.permutation(5)
    assert rand_distance(a, b) == pytest.approx(rand_distance(perm[a], b))
    assert rand_distance(a, b) == pytest.approx(rand_distance(b, a))


def test_rand_on_the_strip():
    # rows 4, 4: C = 6 + 6; columns 2, 6: 1 + 15; cells 2, 2, 4: 1 + 1 + 6 -> (12 + 16 - 16) / C(8, 2)
    assert rand_distance(A, B) == pytest.approx(12 / 28)
    # against the one-segment segmentation: 1 - sum C(a_i, 2) / C(n, 2)
    assert rand_distance(A, np.zeros(8)) == pytest.approx(1 - 12 / 28)


def test_rand_against_all_pairs():
    rng = np.random.default_rng(3)
    a, b = rng.integers(0, 4, 40), rng.integers(0, 3, 40)
    i, j = np.triu_indices(40, 1)
    brute = np.mean((a[i] == a[j]) != (b[i] == b[j]))
    assert rand_distance(a, b) == pytest.approx(brute)


# ---------------------------------------------------------------------------------------------------------------------
# Hamming distance


def test_hamming_on_the_strip():
    # A0 = quads 0-1, A1 = quads 2-3; B0 = quad 0, B1 = quads 1-3. Rm: B1 (6 faces) best matched by A1 (4): 2 left.
    # Rf: A0 (4) best matched by B0 or B1 (2 each): 2 left. Areas are equal, so counting gives the same.
    hd, rm, rf = hamming_distance(A, B, face_areas(*strip()))
    assert (hd, rm, rf) == pytest.approx((0.25, 0.25, 0.25))
    assert hamming_distance(A, B) == pytest.approx((0.25, 0.25, 0.25))
    # quad 3 twice as wide: areas A0 = 2, A1 = 3, B0 = 1, B1 = 4; A0B0 = 1, A0B1 = 1, A1B1 = 3 -> 1/5 and 1/5
    v, f = strip((0, 1, 2, 3, 5))
    r = evaluate(A, v, f, [B])
    assert (r["hamming"], r["missing_rate"], r["false_alarm_rate"]) == pytest.approx((0.2, 0.2, 0.2))
    assert r["rand_distance"] == pytest.approx(12 / 28)  # Rand and GCE count faces
    assert r["gce"] == pytest.approx(1 / 4)


def test_hamming_is_area_weighted():
    a, b = [0, 0, 1, 1], [0, 0, 0, 1]
    # areas: cells a0b0 = 2, a1b0 = 3, a1b1 = 1. Rm: b0 (5) best a1 (3) -> 2; b1 -> 0. Rf: a1 (4) best b0 (3) -> 1
    assert hamming_distance(a, b, [1, 1, 3, 1]) == pytest.approx((0.25, 2 / 6, 1 / 6))
    # counting faces: b0 (3) best a0 (2) -> 1; a1 (2) best 1 -> 1
    assert hamming_distance(a, b) == pytest.approx((0.25, 0.25, 0.25))


def test_hamming_directions():
    one = np.zeros(8)
    # merging everything: each reference segment lies inside its best match (Rm = 0), the one segment
    # overlaps its best reference segment by 4 of 8 faces (Rf = 1/2); splitting is the mirror image
    assert hamming_distance(one, A) == pytest.approx((0.25, 0.0, 0.5))
    assert hamming_distance(A, one) == pytest.approx((0.25, 0.5, 0.0))


# ---------------------------------------------------------------------------------------------------------------------
# consistency errors


def test_consistency_on_the_strip():
    # cells (A0,B0) = 2 faces: E12 = 1/2, E21 = 0; (A0,B1) = 2: E12 = 1/2, E21 = 2/3; (A1,B1) = 4: E12 = 0, E21 = 1/3
    # sum E12 = 2, sum E21 = 8/3 -> GCE = 2/8; LCE = (2 * 0 + 2 * 1/2 + 4 * 0) / 8
    assert consistency_error(A, B) == pytest.approx((1 / 4, 1 / 8))
    assert consistency_error(B, A) == pytest.approx((1 / 4, 1 / 8))


def test_consistency_zero_for_refinements():
    rng = np.random.default_rng(1)
    a = rng.integers(0, 6, 200)
    assert consistency_error(a, np.zeros(200)) == (0.0, 0.0)
    assert consistency_error(a, np.arange(200)) == (0.0, 0.0)
    assert consistency_error(a, a // 2) == (0.0, 0.0)  # a refines a // 2
    assert consistency_error(a, a // 2, areas=rng.random(200)) == pytest.approx((0.0, 0.0))


def test_consistency_against_face_loop():
    rng = np.random.default_rng(2)
    a, b, w = rng.integers(0, 4, 60), rng.integers(0, 5, 60), rng.random(60) + 0.1
    for areas in (None, w):
        ww = np.ones(60) if areas is None else w
        e12 = np.array([1 - ww[(a == a[f]) & (b == b[f])].sum() / ww[a == a[f]].sum() for f in range(60)])
        e21 = np.array([1 - ww[(a == a[f]) & (b == b[f])].sum() / ww[b == b[f]].sum() for f in range(60)])
        gce, lce = consistency_error(a, b, areas=areas)
        assert gce == pytest.approx(min(e12.sum(), e21.sum()) / 60)
        assert lce == pytest.approx(np.minimum(e12, e21).sum() / 60)
        assert lce <= gce


# ---------------------------------------------------------------------------------------------------------------------
# cut discrepancy


def test_cut_vertices_of_the_strip():
    v, f = strip()
    assert cut_vertices(f, A).tolist() == [2, 7]  # (2, 0) and (2, 1)
    assert cut_vertices(f, np.zeros(8)).tolist() == []
    # face 0 = (0, 1, 6) alone: its diagonal (0, 6) and its edge (1, 6) to quad 1 are cut; (0, 1) is a border
    assert cut_vertices(f, [0, 1, 1, 1, 1, 1, 1, 1]).tolist() == [0, 1, 6]


def test_average_radius():
    # two triangles, point reflections of each other: centroids +-c, equal areas -> |c|
    p = np.array([[1.0, 0, 0], [2, 0, 0], [1, 1, 0]])
    v = np.vstack([p, -p])
    r = average_radius(v, [[0, 1, 2], [3, 4, 5]])
    assert r == pytest.approx(np.linalg.norm(p.mean(axis=0)))
    # area weighting: a big triangle far away pulls the centroid
    q = 10 * np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]) + [100, 0, 0]
    v = np.vstack([p, q])
    cp, cq, ap, aq = p.mean(0), q.mean(0), 0.5, 50.0
    c = (ap * cp + aq * cq) / (ap + aq)
    expect = (ap * np.linalg.norm(cp - c) + aq * np.linalg.norm(cq - c)) / (ap + aq)
    assert average_radius(v, [[0, 1, 2], [3, 4, 5]]) == pytest.approx(expect)


def test_cut_discrepancy_on_the_strip():
    v, f = strip()
    R = average_radius(v, f)
    # every point of each cut is one unit edge away from the other cut
    assert cut_discrepancy(A, B, v, f) == pytest.approx(1 / R)
    assert cut_discrepancy(A, B, v, f, combine="paper") == pytest.approx(2 / R)
    # scaling the mesh changes distances and radius alike
    assert cut_discrepancy(A, B, 7.5 * v, f) == pytest.approx(1 / R)
    # C = cuts at x = 1 and x = 3 against B (x = 1): C to B: 0, 0, 2, 2; B to C: 0, 0
    C = per_quad([0, 1, 1, 2])
    assert cut_discrepancy(C, B, v, f) == pytest.approx((4 / 6) / R)
    assert cut_discrepancy(C, B, v, f, combine="paper") == pytest.approx((1 + 0) / R)
    assert cut_discrepancy(B, C, v, f) == pytest.approx(cut_discrepancy(C, B, v, f))
    assert cut_discrepancy(A, A, v, f) == 0.0
    assert np.isnan(cut_discrepancy(A, np.zeros(8), v, f))  # no cut: undefined


def test_cut_discrepancy_against_all_pairs_shortest_paths():
    p, f, lab = capsule_chain(3, n_around=8, per_length=10)
    rng = np.random.default_rng(4)
    a = lab[f[:, 0]]
    b = rng.permutation(3)[lab[f[:, 1]]]
    b[rng.random(len(f)) < 0.05] = 3
    edges = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
    w = np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1)
    G = sp.csr_matrix((w, (edges[:, 0], edges[:, 1])), shape=(len(p), len(p)))
    D = csgraph.shortest_path(G, directed=False)
    ca, cb = cut_vertices(f, a), cut_vertices(f, b)
    d_ab, d_ba = D[np.ix_(ca, cb)].min(axis=1), D[np.ix_(cb, ca)].min(axis=1)
    R = average_radius(p, f)
    pooled = np.concatenate([d_ab, d_ba]).mean() / R
    assert cut_discrepancy(a, b, p, f) == pytest.approx(pooled)
    assert cut_discrepancy(a, b, p, f, combine="paper") == pytest.approx((d_ab.mean() + d_ba.mean()) / R)


def test_cut_discrepancy_on_disconnected_mesh_uses_straight_lines():
    v, f = strip((0, 1, 2))
    v2, f2 = np.vstack([v, v + [10, 0, 0]]), np.vstack([f, f + len(v)])
    a = per_quad([0, 1, 2, 3])  # cuts at x = 1 and x = 11
    b = per_quad([0, 1, 1, 1])  # a cut at x = 1 only: x = 11 cannot reach it along edges, 10 away in a line
    R = average_radius(v2, f2)
    assert cut_discrepancy(a, b, v2, f2) == pytest.approx((0 + 0 + 10 + 10 + 0 + 0) / 6 / R)


# ---------------------------------------------------------------------------------------------------------------------
# every measure


def test_identical_segmentations_score_zero():
    p, f, lab = capsule_chain(3, n_around=8, per_length=10)
    a = lab[f[:, 0]]
    r = evaluate(a, p, f, [a, 10 - a])
    assert [r[k] for k in MEASURES] == [0.0] * len(MEASURES)
    assert r["n_references"] == 2


def test_every_measure_is_invariant_to_relabelling_and_symmetric():
    p, f, lab = capsule_chain(3, n_around=8, per_length=10)
    rng = np.random.default_rng(5)
    a = lab[f[:, 0]]
    b = rng.permutation(3)[lab[f[:, 2]]]
    b[rng.random(len(f)) < 0.1] = 7
    ab = evaluate(a, p, f, [b])
    relabelled = evaluate(rng.permutation(3)[a] * 3 - 20, p, f, [np.array([9, 4, 2, 0, 0, 0, 0, 6])[b]])
    assert relabelled == pytest.approx(ab)
    ba = evaluate(b, p, f, [a])
    for k in ("cut_discrepancy", "hamming", "rand_distance", "gce", "lce"):
        assert ba[k] == pytest.approx(ab[k])
    assert ba["missing_rate"] == pytest.approx(ab["false_alarm_rate"])
    assert 0 < ab["lce"] <= ab["gce"] < 1 and 0 < ab["rand_distance"] < 1 and ab["cut_discrepancy"] > 0


def test_single_segment_against_a_segmentation():
    v, f = strip()
    r = evaluate(np.zeros(8, int), v, f, [A])
    assert r["gce"] == 0.0 and r["lce"] == 0.0
    assert r["rand_distance"] == pytest.approx(1 - 12 / 28)
    assert (r["hamming"], r["missing_rate"], r["false_alarm_rate"]) == pytest.approx((0.25, 0.0, 0.5))
    assert np.isnan(r["cut_discrepancy"])


def test_evaluate_averages_over_the_references():
    v, f = strip()
    C = per_quad([0, 1, 1, 2])
    r = evaluate(A, v, f, [B, C, np.zeros(8)])
    for key, fn in (("rand_distance", rand_distance), ("gce", lambda x, y: consistency_error(x, y)[0])):
        assert r[key] == pytest.approx(np.mean([fn(A, h) for h in (B, C, np.zeros(8))]))
    # CD is undefined against the one-segment reference and left out of the mean
    cds = [cut_discrepancy(A, h, v, f) for h in (B, C)]
    assert r["cut_discrepancy"] == pytest.approx(np.mean(cds))
    assert r["missing_rate"] == pytest.approx(np.mean([hamming_distance(A, h)[1] for h in (B, C, np.zeros(8))]))


def test_leave_one_out():
    v, f = strip()
    ri, cd = rand_distance(A, B), cut_discrepancy(A, B, v, f)
    r = leave_one_out([A, B, A], v, f)
    # human 0 and 2: mean(d(A, B), 0); human 1: d(B, A) twice -> (1/2 + 1 + 1/2) / 3 of d(A, B)
    assert r["rand_distance"] == pytest.approx(2 / 3 * ri)
    assert r["cut_discrepancy"] == pytest.approx(2 / 3 * cd)
    assert r["missing_rate"] == pytest.approx(r["false_alarm_rate"])
    assert r["n_references"] == 3
    assert leave_one_out([A, A], v, f)["hamming"] == 0.0


def test_psb_model_human_baseline(data_dir):
    root = data_dir / "psb-dev"
    import modalparts as mp

    s = mp.load(root / "off" / "241.off")
    segs = [np.loadtxt(p, dtype=int) for p in sorted((root / "seg" / "241").glob("*.seg"))]
    r = leave_one_out(segs, s.points, s.faces)
    # people agree: every measure small but not zero
    for k in MEASURES:
        assert 0 < r[k] < 0.5, k
    e = evaluate(segs[0], s.points, s.faces, segs[1:])
    assert e["rand_distance"] == pytest.approx(np.mean([rand_distance(segs[0], h) for h in segs[1:]]))


# ---------------------------------------------------------------------------------------------------------------------
# errors


def test_input_errors():
    v, f = strip()
    with pytest.raises(InputError, match="differ in length: 4 and 3"):
        rand_distance([0, 0, 1, 1], [0, 1, 1])
    with pytest.raises(InputError, match="has 7 labels, the mesh has 8 faces"):
        evaluate(A[:7], v, f, [B])
    with pytest.raises(InputError, match=r"human_face_labels_list\[1\]` has 9 labels"):
        evaluate(A, v, f, [B, np.zeros(9)])
    with pytest.raises(InputError, match="integer labels, entry 2 is"):
        evaluate(np.r_[0, 0, 0.5, 1, 1, 1, 1, 1], v, f, [B])
    with pytest.raises(InputError, match="must be a list of segmentations"):
        evaluate(A, v, f, B)
    with pytest.raises(InputError, match="is empty"):
        evaluate(A, v, f, [])
    with pytest.raises(InputError, match="at least two"):
        leave_one_out([A], v, f)
    with pytest.raises(InputError, match="`combine` must be one of"):
        cut_discrepancy(A, B, v, f, combine="mean")
    with pytest.raises(InputError, match=r"`faces` should have shape \(F, 3\)"):
        evaluate(A, v, f[:, :2], [B])
    with pytest.raises(InputError, match="outside 0..9"):
        evaluate(A, v, f + 5, [B])
    with pytest.raises(InputError, match="`areas` has 3 values"):
        hamming_distance(A, B, [1, 2, 3])
    with pytest.raises(InputError, match="zero surface area"):
        evaluate(A, np.zeros_like(v), f, [B])


# ---------------------------------------------------------------------------------------------------------------------
# modalparts evaluate


@pytest.fixture()
def strip_files(tmp_path):
    import trimesh

    v, f = strip()
    mesh = tmp_path / "strip.off"
    trimesh.Trimesh(v, f, process=False).export(mesh)
    (tmp_path / "humans").mkdir()
    for name, lab in (("a.seg", A), ("humans/h_2.seg", per_quad([0, 1, 1, 2])), ("humans/h_10.seg", B)):
        np.savetxt(tmp_path / name, lab, fmt="%d")
    return tmp_path, mesh


def parse(argv):
    parser = argparse.ArgumentParser(prog="modalparts")
    evaluate_cli.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["evaluate", *argv])


def test_cli_table_and_json(strip_files, capsys):
    d, mesh = strip_files
    assert evaluate_cli.run(parse([str(d / "a.seg"), str(mesh), str(d / "humans" / "h_10.seg")])) == 0
    out = capsys.readouterr().out
    assert "against 1 segmentation of strip.off (8 faces)" in out
    assert "Rand Index (1 - RI)       0.4286" in out and "Hamming Distance" in out
    assert evaluate_cli.run(parse([str(d / "a.seg"), str(mesh), str(d / "humans"), "--json"])) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["references"] == [str(d / "humans" / "h_2.seg"), str(d / "humans" / "h_10.seg")]  # natural order
    v, f = strip()
    assert r["rand_distance"] == pytest.approx(evaluate(A, v, f, [per_quad([0, 1, 1, 2]), B])["rand_distance"])


def test_cli_undefined_cut_discrepancy(strip_files, capsys):
    d, mesh = strip_files
    np.savetxt(d / "one.seg", np.zeros(8), fmt="%d")
    assert evaluate_cli.run(parse([str(d / "one.seg"), str(mesh), str(d / "a.seg")])) == 0
    assert "undefined" in capsys.readouterr().out
    assert evaluate_cli.run(parse([str(d / "one.seg"), str(mesh), str(d / "a.seg"), "--json"])) == 0
    assert json.loads(capsys.readouterr().out)["cut_discrepancy"] is None


def test_cli_errors(strip_files):
    d, mesh = strip_files
    np.savetxt(d / "short.seg", np.zeros(5), fmt="%d")
    (d / "text.seg").write_text("0\nleg\n")
    (d / "frac.seg").write_text("0\n1.5\n" + "1\n" * 6)
    (d / "empty").mkdir()
    cases = [
        (["short.seg", "mesh", "a.seg"], "short.seg has 5 labels, but strip.off has 8 faces"),
        (["a.seg", "mesh", "short.seg"], "short.seg has 5 labels"),
        (["text.seg", "mesh", "a.seg"], "cannot read .*text.seg: expected one integer label per line"),
        (["frac.seg", "mesh", "a.seg"], "frac.seg: line 2 holds 1.5, not an integer label"),
        (["missing.seg", "mesh", "a.seg"], "no such file: .*missing.seg"),
        (["a.seg", "mesh", "nothing"], "no such file or folder: .*nothing"),
        (["a.seg", "mesh", "empty"], "no .seg files in folder .*empty"),
        (["a.seg", "a.seg", "a.seg"], "unknown format '.seg'"),
    ]
    for argv, message in cases:
        argv = [str(mesh) if x == "mesh" else str(d / x) for x in argv]
        with pytest.raises(InputError, match=message):
            evaluate_cli.run(parse(argv))


def test_cli_main_when_registered(strip_files, capsys):
    from modalparts import cli

    d, mesh = strip_files
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    if "evaluate" not in sub.choices:
        pytest.skip("'evaluate' is not registered in cli.py yet")
    assert cli.main(["evaluate", str(d / "a.seg"), str(mesh), str(d / "humans")]) == 0
    assert "Cut Discrepancy" in capsys.readouterr().out
    assert cli.main(["evaluate", str(d / "a.seg"), str(mesh), str(d / "nothing")]) == 2
    err = capsys.readouterr().err
    assert "no such file or folder" in err and "Traceback" not in err
