"""Section 4's laws against hand-computed single-interval examples, and the report command."""

import json

import numpy as np
import pytest

from rimp_arm.controllers import REGISTRY

LSB = 2 * np.pi / 4096
DT = 0.05


def test_profile_22_area_and_shape():
    """(22a,b): the area under V over the interval is r(t+dt) - psi(t); V starts at V1,
    passes V2 at dt/2 and ends at V3 = [r(t+2dt) - psi(t)] / (2 dt); continuous at dt/2."""
    c = REGISTRY["sampled_velocity_profile"](DT, 3, LSB, kp=1.0)
    c.reset(1)
    c.v3_prev = np.array([[0.10, -0.05, 0.0]])  # V1: the velocity commanded for t
    psi = np.array([[0.2, -0.1, 0.3]])
    d1 = np.array([[0.008, -0.004, 0.001]])  # r(t+dt) - psi(t)
    d2 = np.array([[0.015, -0.009, 0.003]])  # r(t+2dt) - psi(t)
    ref = np.stack([psi, psi + d1, psi + d2], axis=-1)
    v = c.profile(psi, ref, 50)
    h = DT / 50
    np.testing.assert_allclose(v.sum(axis=1) * h, d1, rtol=1e-12)
    v1, v3 = np.array([0.10, -0.05, 0.0]), d2[0] / (2 * DT)
    v2 = 2 * d1[0] / DT - (v1 + v3) / 2
    # midpoint samples: tau = h/2 and dt - h/2, linear in between
    np.testing.assert_allclose(v[0, 0], v1 + 2 * (v2 - v1) * 0.01)
    np.testing.assert_allclose(v[0, -1], v2 + 2 * (v3 - v2) * (0.99 - 0.5))
    np.testing.assert_allclose(v[0, 24], v1 + 2 * (v2 - v1) * 0.49)
    np.testing.assert_allclose(v[0, 25], v2 + 2 * (v3 - v2) * 0.01)
    # the next interval starts from this one's V3
    np.testing.assert_allclose(c.v3_prev[0], v3)


def test_law_22_output_is_gain_times_profile():
    c = REGISTRY["sampled_velocity_profile"](DT, 3, LSB, kp=[0.5, 1.0, 2.0])
    c.reset(1)
    psi = np.zeros((1, 3))
    ref = np.stack([psi, psi + 0.002, psi + 0.004], axis=-1)
    u = c.step(psi, ref, 50)
    # V1 = 0, V3 = 0.04, V2 = 0.08 - 0.02 = 0.06 rad/s; area 0.002 rad
    np.testing.assert_allclose(u.sum(axis=1) * DT / 50, [[0.5 * 0.002, 0.002, 2 * 0.002]])


def test_table_25_indexing_and_init():
    c = REGISTRY["sampled_table"](DT, 3, LSB, kp=1.0, range_lsb=4)
    c.reset(1)
    d = np.array([[0.0, 0.99, 1.0]]) * LSB
    np.testing.assert_array_equal(c.bin_of(d), [[4, 4, 5]])  # l = 0, 0, 1 (+L = 4)
    d = np.array([[-0.01, -1.0, -4.5]]) * LSB
    np.testing.assert_array_equal(c.bin_of(d), [[3, 3, -1]])  # l = -1, -1, outside
    # u^(l) = K_p0 (l + 1/2) dpsi / dt
    np.testing.assert_allclose(c.table[0, 0], (np.arange(-4, 4) + 0.5) * LSB / DT)
    # outside the table: the edge entry extrapolated proportionally
    u = c.command(np.array([[7.0, -7.0, 2.5]]) * LSB)
    np.testing.assert_allclose(u[0], [7.0 * LSB / DT, -7.0 * LSB / DT, 2.5 * LSB / DT])


@pytest.mark.parametrize("literal", [False, True])
def test_table_26_updates_one_entry(literal):
    """(26): only the entry used over the last interval moves, by alpha u^(l) sgn eps
    (times sgn d when direction-aware)."""
    alpha = 0.1
    c = REGISTRY["sampled_table"](
        DT, 3, LSB, kp=1.0, alpha=alpha, range_lsb=8, literal_sign=literal
    )
    c.reset(1)
    t0 = c.table.copy()
    psi = np.zeros((1, 3))
    d = np.array([[3.2, -2.7, 5.0]]) * LSB  # bins l = 3, -3, 5
    c.step(psi, np.stack([psi, psi + d], axis=-1), 50)
    np.testing.assert_array_equal(c.table, t0)  # nothing to judge yet
    # joints 0 and 1 lag by 2 LSB in their direction of motion; joint 2 is within 0.3 LSB
    psi1 = d - np.array([[2.0, -2.0, 0.3]]) * LSB
    c.step(psi1, np.stack([d, d], axis=-1), 50)
    changed = np.argwhere(c.table != t0)
    assert sorted(map(tuple, changed)) == [(0, 0, 3 + 8), (0, 1, -3 + 8)]
    np.testing.assert_allclose(c.table[0, 0, 11], t0[0, 0, 11] * (1 + alpha))
    expected = (1 - alpha) if literal else (1 + alpha)  # u < 0 there
    np.testing.assert_allclose(c.table[0, 1, 5], t0[0, 1, 5] * expected)


def test_identify_finds_flow_source_joints():
    """Model (3) fitted along the painting path: g psi' dominates J psi'' and the fitted
    time constants are below half the 50 ms sampling interval (the paper found 1-2 ms on
    RIMP-1000; this plant, sized for its rated payload, is slower: model README)."""
    from rimp_arm.studies.reproduce import identify

    s = identify(duration=6.0).summary()
    for name, j in s["joints"].items():
        assert j["g_dominance"] > 3.0, (name, j)
        assert 0 < j["tau_max_ms"] <= 25.0, (name, j)  # half the sampling interval
        assert j["gain_min"] > 0


# the whole `reproduce --quick` (report, metrics, plots, map, section 3) is checked where
# the README shows it: tests/test_docs.py, `_check_reproduce`


@pytest.mark.slow
def test_reproduce_section_4_alone_has_no_section_3(tmp_path):
    """section="4" runs and reports the hydraulic arm's claims only."""
    from rimp_arm.studies.reproduce import reproduce

    four = reproduce(tmp_path / "four", quick=True, echo=lambda *_: None, section="4")
    assert "section3" not in four
    assert "## Section 3" not in (tmp_path / "four" / "report.md").read_text()


@pytest.mark.slow
def test_reproduce_on_dask_gives_the_same_report(tmp_path):
    """The reproduction through the sweeps' Dask LocalCluster (2 worker processes) gives
    the report and every metric (but wall-clock figures) of the in-process one."""
    from rimp_arm.studies.reproduce import reproduce

    wall = ("wall_time_s", "real_time_factor", "sim_seconds_per_wall_second")

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items() if k not in wall}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    # section 4: the jobs that go to the cluster (section 3 runs in-process either way)
    a = reproduce(tmp_path / "a", quick=True, echo=lambda *_: None, workers=0, section="4")
    b = reproduce(tmp_path / "b", quick=True, echo=lambda *_: None, workers=2, section="4")
    assert json.dumps(clean(a), sort_keys=True) == json.dumps(clean(b), sort_keys=True)
    ra = (tmp_path / "a" / "report.md").read_text().replace(str(tmp_path / "a"), "OUT")
    rb = (tmp_path / "b" / "report.md").read_text().replace(str(tmp_path / "b"), "OUT")
    assert ra == rb
