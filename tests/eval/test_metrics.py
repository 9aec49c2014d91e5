"""Metrics (Sec. 5.1-5.2) against sklearn's CCA, scipy, and closed forms."""

import numpy as np
import pytest
from scipy import stats
from sklearn.cross_decomposition import CCA

from hmjax.eval.cca import first_cca, global_cca, mismatched_pairs, ridge_cca, turn_cca
from hmjax.eval.kld import gaussian_kl, kld_gaussian, kld_knn


def _correlated(rng, n=400, dx=6, dy=3, strength=0.8):
    z = rng.normal(size=(n, 1))
    x = rng.normal(size=(n, dx)) + strength * z @ rng.normal(size=(1, dx))
    y = rng.normal(size=(n, dy)) + strength * z @ rng.normal(size=(1, dy))
    return x @ rng.normal(size=(dx, dx)), y


def test_first_cca_matches_sklearn(rng):
    for _ in range(3):
        x, y = _correlated(rng)
        cca = CCA(n_components=1, scale=False, max_iter=5000, tol=1e-12).fit(x, y)
        u, v = cca.transform(x, y)
        expected = abs(np.corrcoef(u[:, 0], v[:, 0])[0, 1])
        assert first_cca(x, y) == pytest.approx(expected, abs=1e-6)


def test_first_cca_one_dimensional_is_abs_pearson(rng):
    x, y = rng.normal(size=200), rng.normal(size=200)
    y = y - 0.7 * x
    assert first_cca(x[:, None], y[:, None]) == pytest.approx(abs(stats.pearsonr(x, y)[0]))


def test_first_cca_invariances_and_degenerate(rng):
    x, y = _correlated(rng)
    a = rng.normal(size=(6, 6))
    assert first_cca(x @ a + 3.0, y * 5 - 1) == pytest.approx(first_cca(x, y), abs=1e-9)
    assert np.isnan(first_cca(np.ones((50, 3)), y[:50]))
    # A constant column is ignored, not a perfect correlate.
    xc = np.column_stack([x[:, :2], np.full(len(x), 2.0)])
    assert first_cca(xc, y) == pytest.approx(first_cca(x[:, :2], y), abs=1e-9)
    with pytest.raises(ValueError, match="equal lengths"):
        first_cca(x, y[:-1])


def test_turn_and_global(rng):
    xs, ys = [], []
    for _ in range(5):
        x, y = _correlated(rng, n=int(rng.integers(50, 100)))
        xs.append(x)
        ys.append(y)
    mean, values = turn_cca(xs, ys)
    assert values.shape == (5,)
    assert mean == pytest.approx(np.mean([first_cca(x, y) for x, y in zip(xs, ys, strict=False)]))
    assert global_cca(xs, ys) == pytest.approx(first_cca(np.concatenate(xs), np.concatenate(ys)))


def test_mismatched_pairs_derangement_and_lengths(rng):
    lengths = [10, 20, 30, 40, 50]
    xs = [np.full((n, 1), i, float) for i, n in enumerate(lengths)]
    ys = [np.full((n, 2), i, float) for i, n in enumerate(lengths)]
    for _ in range(20):
        mx, my = mismatched_pairs(xs, ys, rng)
        for i, (a, b) in enumerate(zip(mx, my, strict=False)):
            assert a[0, 0] == i and b[0, 0] != i  # own x, another utterance's y
            assert len(a) == len(b) == min(lengths[i], lengths[int(b[0, 0])])
    # Independent signals: the mismatched CCA is near chance, the matched one high.
    xs = [rng.normal(size=(200, 2)) for _ in range(10)]
    ys = [x @ rng.normal(size=(2, 3)) + 0.1 * rng.normal(size=(200, 3)) for x in xs]
    assert turn_cca(xs, ys)[0] > 0.95
    assert turn_cca(*mismatched_pairs(xs, ys, rng))[0] < 0.4


def test_gaussian_kl_against_scipy_monte_carlo(rng):
    mp, mq = rng.normal(size=3), rng.normal(size=3)
    a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    cp, cq = a @ a.T + np.eye(3), b @ b.T + np.eye(3)
    p, q = stats.multivariate_normal(mp, cp), stats.multivariate_normal(mq, cq)
    x = p.rvs(size=400_000, random_state=np.random.default_rng(1))
    mc = np.mean(p.logpdf(x) - q.logpdf(x))
    assert gaussian_kl(mp, cp, mq, cq) == pytest.approx(mc, rel=0.02)
    assert gaussian_kl(mp, cp, mp, cp) == pytest.approx(0.0, abs=1e-12)
    # 1-d closed form: log(s_q/s_p) + (s_p^2 + (m_p-m_q)^2)/(2 s_q^2) - 1/2
    expected = np.log(2.0) + (1 + 1) / 8 - 0.5
    assert gaussian_kl([0.0], [[1.0]], [1.0], [[4.0]]) == pytest.approx(expected)


def test_kld_gaussian_and_knn_agree_on_gaussian_data(rng):
    cov_p = np.array([[1.0, 0.3, 0.0], [0.3, 2.0, 0.2], [0.0, 0.2, 0.5]])
    cov_q = 0.5 * np.eye(3)
    orig = [rng.multivariate_normal(np.zeros(3), cov_p, size=3000) for _ in range(3)]
    synth = [rng.multivariate_normal([0.5, 0, 0], cov_q, size=3000) for _ in range(3)]
    exact = gaussian_kl(np.zeros(3), cov_p, np.array([0.5, 0, 0]), cov_q)
    po, ps = np.concatenate(orig), np.concatenate(synth)
    fitted = gaussian_kl(po.mean(0), np.cov(po.T), ps.mean(0), np.cov(ps.T))
    assert kld_gaussian(orig, synth) == pytest.approx(fitted, rel=1e-4)
    assert kld_gaussian(orig, synth) == pytest.approx(exact, rel=0.1)
    # kNN: consistent, but converges slowly where q is narrower than p (p's tails); check
    # it on a wider q, where 9,000 frames suffice.
    wide = [
        rng.multivariate_normal([0.5, 0, 0], np.diag([2.0, 3.0, 1.0]), size=3000) for _ in range(3)
    ]
    exact_wide = gaussian_kl(np.zeros(3), cov_p, np.array([0.5, 0, 0]), np.diag([2.0, 3, 1]))
    assert kld_knn(orig, wide, rng=rng) == pytest.approx(exact_wide, rel=0.15)
    assert kld_knn(orig, synth, rng=rng) > kld_knn(orig, wide, rng=rng)
    same = [rng.multivariate_normal(np.zeros(3), cov_p, size=3000) for _ in range(3)]
    assert abs(kld_knn(orig, same, rng=rng)) < 0.1
    # Direction: KL(p||q) with q much narrower is large; the reverse is smaller.
    assert kld_gaussian(orig, synth) > kld_gaussian(synth, orig)


def test_segment_cca_matches_per_utterance_svd(rng):
    from hmjax.eval.cca import segment_cca

    xs, ys = [], []
    for n in (2, 3, 7, 50, 120):
        x, y = _correlated(rng, n=n)
        xs.append(x + 100.0)  # a large offset: centring must be per segment
        ys.append(y)
    xs.append(np.column_stack([rng.normal(size=(40, 4)), np.ones(40), rng.normal(size=40)]))
    ys.append(rng.normal(size=(40, 3)))
    xs.append(np.ones((30, 6)))  # no variation -> NaN
    ys.append(rng.normal(size=(30, 3)))
    got = segment_cca(xs, ys)

    # Oracle: an independent SVD of orthonormal bases of the centred data (Björck-Golub).
    def svd_cca(x, y):
        def basis(a):
            u, s, _ = np.linalg.svd(a - a.mean(0), full_matrices=False)
            return u[:, s > 1e-8 * s[0]] if s[0] > 1e-12 else u[:, :0]

        qx, qy = basis(x), basis(y)
        if qx.shape[1] == 0 or qy.shape[1] == 0 or len(x) < 2:
            return np.nan
        return min(np.linalg.svd(qx.T @ qy, compute_uv=False)[0], 1.0)

    expected = [svd_cca(x, y) for x, y in zip(xs, ys, strict=True)]
    np.testing.assert_allclose(got, expected, atol=1e-6)
    np.testing.assert_allclose(got, [first_cca(x, y) for x, y in zip(xs, ys, strict=True)])


def test_cca_against_a_reference_equals_the_list_metrics(rng):
    from hmjax.eval.cca import cca_against, pool, reference

    xs, ys = [], []
    for n in (2, 9, 60, 140):
        x, y = _correlated(rng, n=n, dx=3, dy=6)
        xs.append(x + 5.0)
        ys.append(y - 2.0)
    ref = reference(ys)
    for candidate in (xs, pool(xs)):
        values, glob = cca_against(candidate, ref)
        expected = [first_cca(x, y) for x, y in zip(xs, ys, strict=True)]
        np.testing.assert_allclose(values, expected, atol=1e-9)
        assert glob == pytest.approx(global_cca(xs, ys), abs=1e-12)
    np.testing.assert_allclose(ref.cov, np.cov(np.concatenate(ys).T))
    with pytest.raises(ValueError, match="equal lengths"):
        cca_against([x[:-1] for x in xs], ref)


# --- the ridged CCA of the simulated corpus's coupling check


@pytest.mark.parametrize("n,p,q,coupling", [(400, 6, 3, 0.8), (300, 2, 2, 0.3), (500, 4, 1, 1.5)])
def test_first_canonical_correlation_matches_sklearn(rng, n, p, q, coupling):
    x = rng.standard_normal((n, p)) @ rng.standard_normal((p, p))
    y = coupling * x[:, :q] @ rng.standard_normal((q, q)) + rng.standard_normal((n, q))
    ours = ridge_cca(x, y)
    cca = CCA(n_components=1, scale=True, max_iter=5000, tol=1e-12).fit(x, y)
    u, v = cca.transform(x, y)
    reference = abs(np.corrcoef(u[:, 0], v[:, 0])[0, 1])
    assert ours == pytest.approx(reference, abs=2e-4)


def test_first_canonical_correlation_invariances_and_errors(rng):
    x = rng.standard_normal((200, 3))
    y = x[:, :1] + 0.5 * rng.standard_normal((200, 1))
    r = ridge_cca(x, y)
    # affine maps of either block leave canonical correlations unchanged
    a = rng.standard_normal((3, 3)) + 3 * np.eye(3)
    assert ridge_cca(x @ a + 7.0, -2 * y + 1) == pytest.approx(r, abs=1e-6)
    assert ridge_cca(x, x[:, 1] * 2 + 1) == pytest.approx(1.0, abs=1e-5)
    with pytest.raises(ValueError, match="same number of rows"):
        ridge_cca(x, y[:-1])
    with pytest.raises(ValueError, match="at least 2 rows"):
        ridge_cca(x[:1], y[:1])
