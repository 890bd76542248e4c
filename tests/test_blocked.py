"""Tests of the blocked, parallel DSMC kernel (dsmc/blocked.py).

Tolerance tiers: exact identities (reshuffle a permutation, SplitMix64 reference values,
results independent of the thread count) bit for bit; float32 storage at float32
precision (energy ledger against the stored energy < 1e-7 per output interval); physics
against kinetic theory at the issue's tolerances (Haff's tau0 0.3 %, exponents 0.02, a2
within 3 standard errors), at reduced sizes with *small* blocks (2048-4096 particles, 10-25
blocks) so that the blocking and the reshuffling are exercised harder than with the
default 2^15. A deliberately bad configuration (blocks of ~140 particles never reshuffled)
must fail the same checks. The a2 check compares with the unblocked serial kernel, the
test that would see correlations introduced by blocking.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from bouncelab.errors import ParameterError
from dsmc import blocked, cooling, kernel, laws, theory

N_HAFF = 100_000  # tau0 scatters by ~0.1 % per run at this N: the 0.3 % target is resolved
B_TEST = 4096  # particles per block in the physics tests (25 blocks at N_HAFF)
THREADS = sorted({1, min(2, blocked.max_threads())})


def _run(cor, n, *, seed, threads=None, block_size=B_TEST, **kw):
    return cooling.run_cooling(
        cor,
        n_particles=n,
        rng=np.random.default_rng(seed),
        kernel="blocked",
        threads=threads,
        block_size=block_size,
        **kw,
    )


def _a2_late(res, skip=10.0, n_batch=5):
    """Mean a2 after ``skip`` collisions per particle and its batch-means standard error."""
    x = res.extra["a2"][res.collisions_per_particle[1:] >= skip]
    m = len(x) // n_batch
    batches = [x[k * m : (k + 1) * m].mean() for k in range(n_batch)]
    return float(x.mean()), float(np.std(batches, ddof=1) / np.sqrt(n_batch))


# ------------------------------------------------------------------ exact identities


def test_splitmix64_reference_values():
    # SplitMix64 (Vigna) from seed 0: first outputs 0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4
    st = blocked.splitmix64_states(0, 1)
    assert int(st[0, 0]) == 0xE220A8397B1DCDAF
    assert int(st[0, 1]) == 0x6E789E6AA1B965F4
    assert len({int(x) for x in blocked.splitmix64_states(7, 50).ravel()}) == 200


def test_reshuffle_is_a_permutation_that_mixes_blocks():
    N = 40_000
    nb = blocked.n_blocks(N, 2000)
    assert nb == 20
    v = np.zeros((N, 3), dtype=np.float32)
    v[:, 0] = np.arange(N)  # particle labels (exact in float32 below 2^24)
    v[:, 1] = np.arange(N) % 7
    bounds = (np.arange(nb + 1) * N) // nb
    old_block = np.repeat(np.arange(nb), np.diff(bounds))
    buf = np.empty_like(v)
    new_bounds = np.empty_like(bounds)
    rs = blocked.splitmix64_states(3, nb + 1)
    blocked._shuffle_par(v, bounds, rs)  # in the kernel: at the end of the blocks' step
    blocked._transpose_par(v, buf, bounds, new_bounds, 5)
    lab = buf[:, 0].astype(np.int64)
    assert np.array_equal(np.sort(lab), np.arange(N))  # nothing lost or duplicated
    assert np.array_equal(buf[:, 1], (lab % 7).astype(np.float32))  # rows move whole
    assert new_bounds[0] == 0 and new_bounds[-1] == N and np.all(np.diff(new_bounds) >= 2)
    new_block = np.repeat(np.arange(nb), np.diff(new_bounds))
    # every new block takes N/nb^2 = 100 particles from every old block
    counts = np.zeros((nb, nb), dtype=int)
    np.add.at(counts, (new_block, old_block[lab]), 1)
    assert counts.min() == counts.max() == 100
    # and which ones is random: neighbours in an old block share a new block with
    # probability ~1/nb, as for a uniform permutation (not ~1, as without the shuffle)
    pos = np.empty(N, dtype=np.int64)
    pos[lab] = np.arange(N)
    same = new_block[pos[:-1]] == new_block[pos[1:]]
    same = same[old_block[:-1] == old_block[1:]]
    assert abs(same.mean() - 1.0 / nb) < 5 * np.sqrt(1.0 / nb / len(same))


def test_same_results_for_any_thread_count_and_run_to_run():
    cor = laws.stochastic()
    runs = [_run(cor, 30_000, seed=5, threads=t, block_size=2048, decades=1.5) for t in THREADS * 2]
    assert runs[0].extra["n_blocks"] == 16 and runs[0].extra["reshuffles"] > 5
    for r in runs[1:]:
        np.testing.assert_array_equal(r.T, runs[0].T)
        np.testing.assert_array_equal(r.extra["a2"], runs[0].extra["a2"])
        assert r.accepted == runs[0].accepted and r.candidates == runs[0].candidates
    other = _run(cor, 20_000, seed=6, block_size=2048, decades=1.0)
    assert not np.array_equal(other.T[1:10], runs[0].T[1:10])


def test_every_parallel_kernel_is_its_own_python_function():
    # numba's cache keys machine code by module, function name and line, not by the
    # parallel flag: two dispatchers of one Python function (parallel=True and not) load
    # each other's code, and the prange loops ran on one thread (issue 15)
    disp = [
        f for f in vars(blocked).values() if hasattr(f, "py_func") and hasattr(f, "targetoptions")
    ]
    names = [(f.py_func.__module__, f.py_func.__qualname__) for f in disp]
    assert len(names) == len(set(names))
    par = {f.py_func.__name__ for f in disp if f.targetoptions.get("parallel")}
    assert {
        "_blocks_par",
        "_output_par",
        "_shuffle_par",
        "_transpose_par",
        "_output_transpose_par",
        "touch_only",
    } <= par


def test_fused_reshuffle_equals_the_separate_passes(rng):
    # the in-block shuffle at the end of a step = the step, then the shuffle (same
    # streams); the output pass fused with the transpose = the output, then the transpose
    N, nb = 20_000, 10
    v0 = rng.standard_normal((N, 3)).astype(np.float32)
    bounds = (np.arange(nb + 1) * N) // nb
    ncand = np.full(nb, 3000, dtype=np.int64)
    kind, eps_c, beta, codes, params = laws.constant(0.7).kernel_args()
    vT = np.sqrt(2.0)
    out = []
    for fused in (True, False):
        v = v0.copy()
        rs = blocked.splitmix64_states(9, nb)
        res = np.zeros((nb, 4))
        args = (bounds, rs, ncand, 7 * vT, vT, 1.0, kind, eps_c, beta, codes, params, res)
        blocked._blocks_par(v, *args, fused)
        if not fused:
            blocked._shuffle_par(v, bounds, rs)
        out.append((v, rs, res))
    for a, b in zip(*out, strict=True):
        np.testing.assert_array_equal(a, b)
    v = out[0][0]
    m = v.astype(np.float64).mean(axis=0)
    nbd1, nbd2 = np.empty_like(bounds), np.empty_like(bounds)
    buf1, buf2 = np.empty_like(v), np.empty_like(v)
    mom1, mom2 = np.zeros((nb, 9)), np.zeros((nb, 9))
    blocked._output_transpose_par(v, buf1, bounds, nbd1, 3, m[0], m[1], m[2], 0.8, mom1)
    w = v.copy()
    blocked._output_par(w, bounds, m[0], m[1], m[2], 0.8, mom2)
    blocked._transpose_par(w, buf2, bounds, nbd2, 3)
    np.testing.assert_array_equal(buf1, buf2)
    np.testing.assert_array_equal(nbd1, nbd2)
    np.testing.assert_allclose(mom1.sum(axis=0), mom2.sum(axis=0), rtol=1e-12, atol=1e-9)


def test_output_pass_removes_the_mean_and_rescales_exactly(rng):
    # the output pass on float32 storage: v <- (v - m) f rounded once per component, and
    # the sums before and after are those of the stored values (float64)
    v = (rng.standard_normal((3000, 3)) * 2.0 + 0.3).astype(np.float32)
    bounds = np.array([0, 1000, 3000])
    out = np.zeros((2, 9))
    v64 = v.astype(np.float64)
    m = v64.mean(axis=0)
    blocked._output_par(v, bounds, m[0], m[1], m[2], 0.5, out)
    np.testing.assert_array_equal(v, ((v64 - m) * 0.5).astype(np.float32))
    for b in range(2):
        a, w = v64[bounds[b] : bounds[b + 1]], v[bounds[b] : bounds[b + 1]].astype(np.float64)
        q = np.sum(w * w, axis=1)
        ref = [*a.sum(axis=0), np.sum(a * a), *w.sum(axis=0), q.sum(), np.sum(q * q)]
        np.testing.assert_allclose(out[b], ref, rtol=1e-12, atol=1e-9)


def test_float32_collision_rounds_once(rng):
    # Eq. (35) on float32 storage: the float64 result rounded once per component
    for eps in (0.9, -0.4, 1.3):
        v = rng.standard_normal((2, 3)).astype(np.float32)
        e = rng.standard_normal(3)
        e /= np.linalg.norm(e)
        v64 = v.astype(np.float64)
        gn64 = kernel.collide(v64, 0, 1, e[0], e[1], e[2], eps)
        gn32 = kernel.collide(v, 0, 1, e[0], e[1], e[2], eps)
        assert gn32 == gn64
        np.testing.assert_array_equal(v, v64.astype(np.float32))


def test_disk_collision_is_malleys_unit_vector_and_inlined(rng):
    # e = (d / (h |g| z)) is a unit vector with e . ghat = z, and d2 is the exact change of
    # |v_i|^2 + |v_j|^2; _collide_disk takes scalars only and is inlined into the candidate
    # loop (inlining cut the collision step by 17-19 %, REPORT "Issue 15, round 5")
    assert blocked._collide_disk.targetoptions.get("inline") == "always"
    for _ in range(2000):
        vi, vj = rng.standard_normal(3), rng.standard_normal(3)
        g = vi - vj
        while True:
            a, c = rng.uniform(-1, 1, 2)
            if a * a + c * c < 1.0:
                break
        eps = rng.uniform(-0.5, 1.0)
        g2 = float(g @ g)
        z2 = 1.0 - (a * a + c * c)
        gabs, z = np.sqrt(g2), np.sqrt(z2)
        dx, dy, dz, d2 = blocked._collide_disk(g[0], g[1], g[2], g2, gabs, a, c, z2, z, eps)
        d = np.array([dx, dy, dz])
        e = d / (0.5 * (1.0 + eps) * gabs * z)
        assert abs(e @ e - 1.0) < 1e-12 and abs(e @ g / gabs - z) < 1e-12
        de = (vi - d) @ (vi - d) + (vj + d) @ (vj + d) - vi @ vi - vj @ vj
        assert abs(de - d2) <= 1e-12 * (vi @ vi + vj @ vj)


@pytest.mark.parametrize("eps", [0.9, 0.3, -0.4])
def test_energy_ledger_matches_stored_float32_energy(eps):
    res = _run(laws.constant(eps), 20_000, seed=2, block_size=2048, tau_max=3.0, decades=30)
    assert res.accepted > 5e4 and res.extra["n_blocks"] == 10
    # rounding of one output interval: a random walk of ~1e-9 (float32 epsilon 6e-8)
    assert 0 < res.extra["energy_drift_max"] < 1e-7
    assert res.T[-1] < 0.5


def test_elastic_gas_keeps_temperature_to_float32_precision():
    res = _run(laws.constant(1.0), 20_000, seed=4, block_size=2048, tau_max=20.0)
    assert res.collisions_per_particle[-1] > 50
    np.testing.assert_allclose(res.T, 1.0, rtol=0, atol=1e-6)


# ------------------------------------------------------------------ physics vs theory


def _haff(eps, threads, **kw):
    res = _run(laws.constant(eps), N_HAFF, seed=11, threads=threads, decades=4, **kw)
    lt = cooling.linear_tau0(
        res.tau, res.T, T0=1.0, k=2, skip_collisions=5, cpp=res.collisions_per_particle
    )
    return res, lt / theory.haff_tau0(eps) - 1.0


def _serial_a2(eps, n, seed, decades=4.0, n_out=120, skip=10.0, n_batch=5):
    """a2 of the serial (unblocked, float64) kernel: late-time mean and batch-means error."""
    rng = np.random.default_rng(seed)
    v = cooling.maxwellian(n, rng=rng)
    rs = rng.integers(0, 2**64, size=4, dtype=np.uint64)
    fstate = np.array([0.0, 1.0, 7.0, 0.0, 0.0])
    icount = np.zeros(3, dtype=np.int64)
    kind, eps_c, beta, codes, params = laws.constant(eps).kernel_args()
    t0 = theory.haff_tau0(eps)
    cpp, a2 = [], []
    for t in t0 * np.geomspace(1e-2, 10 ** (decades / 2), n_out):
        o2, oa = np.zeros(1), np.zeros(1, dtype=np.int64)
        kernel._run(
            v, rs, fstate, icount, np.array([t]), -1.0, kind, eps_c, beta, codes, params,
            1.0, True, o2, oa, 2**62,
        )  # fmt: skip
        q = np.sum(v * v, axis=1)
        cpp.append(2.0 * oa[0] / n)
        a2.append(0.6 * np.mean(q * q) / np.mean(q) ** 2 - 1.0)
    x = np.array(a2)[np.array(cpp) >= skip]
    m = len(x) // n_batch
    batches = [x[k * m : (k + 1) * m].mean() for k in range(n_batch)]
    return float(x.mean()), float(np.std(batches, ddof=1) / np.sqrt(n_batch))


def _check_a2(res, eps):
    """a2 of the blocked run against the unblocked serial DSMC (3 sigma) and the theory.

    The first Sonine approximation a2(eps) is not exact: both kernels measure 0.048 at
    eps = 0.5 (theory 0.0525) and -0.0161 at eps = 0.9 (theory -0.0146). It neglects a3
    and the nonlinear terms, which are of the same order as a2 (Brilliantov & Poeschel,
    EPL 74, 424 (2006); simulations reviewed by Santos & Montanero, Granular Matter 11,
    157 (2009)); against it the check is 12 % (the approximation's error, ~11 % for the
    serial kernel at eps = 0.9) plus three of the run's standard errors. The test that
    catches correlations from blocking is the one against the serial DSMC.
    """
    a2, err = _a2_late(res)
    a2_s, err_s = _serial_a2(eps, N_HAFF, seed=12)
    a2_th = theory.sonine_a2(eps)
    assert err < 0.05 * abs(a2_th) and err_s < 0.05 * abs(a2_th)  # resolved to 5 %
    assert abs(a2 - a2_s) < 3 * np.hypot(err, err_s), (a2, err, a2_s, err_s)
    assert abs(a2 - a2_th) < 0.12 * abs(a2_th) + 3 * err, (a2, err, a2_th)


@pytest.mark.parametrize("threads", THREADS)
def test_haff_tau0_and_sonine_a2_eps05(threads):
    res, dev = _haff(0.5, threads)
    assert res.bound_violations == 0 and res.extra["reshuffles"] > 20
    assert abs(dev) < 0.003  # with the Sonine factor (which is 0.98 % here)
    _check_a2(res, 0.5)


@pytest.mark.slow
def test_haff_tau0_and_sonine_a2_eps09():
    res, dev = _haff(0.9, 2)
    assert abs(dev) < 0.003
    _check_a2(res, 0.9)


def test_blocks_never_reshuffled_fail_the_same_checks():
    # ~140 particles per block, never mixed: each block keeps its momentum, T cannot fall
    # far below T0/140 and the velocity distribution is no longer the cooling state's
    tau_4 = theory.haff_tau0(0.5) * 99.0  # where Haff's T is 1e-4
    res = _run(laws.constant(0.5), 20_000, seed=11, block_size=64, reshuffle_every=0, tau_max=tau_4)
    assert res.extra["n_blocks"] == 141 and res.extra["reshuffles"] == 0
    lt = cooling.linear_tau0(
        res.tau, res.T, T0=1.0, k=2, skip_collisions=5, cpp=res.collisions_per_particle
    )
    assert abs(lt / theory.haff_tau0(0.5) - 1.0) > 0.03
    a2, err = _a2_late(res)
    assert abs(a2 - theory.sonine_a2(0.5)) > 0.5 * theory.sonine_a2(0.5)


def test_viscoelastic_exponent():
    cor = laws.viscoelastic(0.0467)
    res = _run(cor, 20_000, seed=31, block_size=2048, decades=4)
    f = cooling.fit_cooling(res.tau, res.T, T0=1.0, window_decades=2)
    assert f["k"] == pytest.approx(5.0 / 3.0, abs=0.02)
    np.testing.assert_allclose(res.T, theory.theory_temperature(res.tau, cor), rtol=0.02)


def test_stochastic_exponent_50_29():
    cor = laws.stochastic()
    res = _run(cor, 20_000, seed=41, block_size=2048, decades=5)
    assert res.reached_target
    f = cooling.fit_cooling(res.tau, res.T, T0=1.0, window_decades=3)
    assert f["k"] == pytest.approx(50.0 / 29.0, abs=0.02)
    np.testing.assert_allclose(res.T, theory.theory_temperature(res.tau, cor), rtol=0.02)


# ------------------------------------------------------------------ options


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kernel": "gpu"}, "kernel"),
        ({"kernel": "blocked", "threads": 0}, "threads"),
        ({"kernel": "blocked", "threads": 10_000}, "threads"),
        ({"kernel": "blocked", "block_size": 8}, "block_size"),
        ({"kernel": "blocked", "reshuffle_every": -1}, "reshuffle_every"),
        ({"kernel": "serial", "threads": 2}, "blocked kernel only"),
    ],
)
def test_bad_kernel_options(kwargs, match, rng):
    with pytest.raises(ParameterError, match=match):
        cooling.run_cooling(laws.constant(0.9), n_particles=100, rng=rng, **kwargs)


def test_threads_setting_is_restored():
    before = numba.get_num_threads()
    _run(laws.constant(0.9), 1000, seed=1, threads=1, decades=0.5)
    assert numba.get_num_threads() == before


@pytest.mark.slow
def test_full_size_blocked_haff_default_blocks():
    """N = 1e6 with the default 2^15 blocks (32 blocks), 5 decades: tau0 and a2."""
    for eps in (0.9, 0.5):
        res = _run(laws.constant(eps), 1_000_000, seed=1, block_size=None, decades=5)
        lt = cooling.linear_tau0(
            res.tau, res.T, T0=1.0, k=2, skip_collisions=5, cpp=res.collisions_per_particle
        )
        assert lt == pytest.approx(theory.haff_tau0(eps), rel=0.003)
        _check_a2(res, eps)


@pytest.mark.parametrize(("kernel", "decades"), [("blocked", 24.0), ("serial", 40.0)])
def test_gas_cools_past_the_rounding_of_its_centre_of_mass(kernel, decades):
    # momentum is conserved only to rounding: without removing the mean velocity T stopped
    # falling at ~1e-16 (float32 storage) and ~6e-33 (float64); both are passed here
    res = cooling.run_cooling(
        laws.constant(0.5),
        n_particles=2000,
        decades=decades,
        rng=np.random.default_rng(5),
        kernel=kernel,
    )
    assert res.reached_target and res.T[-1] <= 10.0**-decades
    # and it still cools as Haff's law (k = 2) over the last decades
    tail = res.T < 10.0 ** -(decades - 4)
    k = -np.polyfit(np.log(res.tau[tail]), np.log(res.T[tail]), 1)[0]
    assert abs(k - 2.0) < 0.05
