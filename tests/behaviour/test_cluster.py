"""Clustering: method choice, stated k criteria, seed stability and degenerate inputs."""

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from evorew.behaviour.cluster import METHODS, cluster, feature_matrix, fit_clusters
from evorew.behaviour.features import features
from tests.behaviour import synth


@pytest.mark.parametrize("method", METHODS)
def test_methods_recover_the_behaviours(zoo_fit, zoo_gmm, method):
    if method == "gmm":
        out = zoo_fit.assign(cluster=zoo_gmm.labels)
    else:
        out = cluster(zoo_fit, method=method, seed=0)
    assert "cluster" in out and len(out) == len(zoo_fit)
    # every cluster is pure up to the pour speeds (subdivided later by naming)
    family = zoo_fit["behaviour"].str.replace(r"^(base|fast|slow)_pour$", "pour", regex=True)
    for c, g in out.groupby("cluster"):
        if c == -1:  # HDBSCAN noise is not a cluster
            continue
        assert family[g.index].nunique() == 1


@pytest.mark.parametrize("method", ["gmm", "kmeans"])
def test_seeds_agree(zoo_fit, zoo_gmm, method):
    a = zoo_gmm if method == "gmm" else fit_clusters(zoo_fit, method, seed=0)
    b = fit_clusters(zoo_fit, method, seed=1)
    assert adjusted_rand_score(a.labels, b.labels) >= 0.9


def test_k_is_chosen_by_the_stated_criterion(zoo_fit, zoo_gmm):
    g = zoo_gmm
    assert g.k == min(g.scores, key=g.scores.get)  # lowest BIC
    km = fit_clusters(zoo_fit, "kmeans", seed=0)
    assert km.k == max(km.scores, key=km.scores.get)  # highest silhouette
    assert fit_clusters(zoo_fit, "kmeans", k=3, seed=0).k == 3


def test_predict_reproduces_the_fit(zoo_fit, zoo_gmm):
    for method in METHODS:
        f = zoo_gmm if method == "gmm" else fit_clusters(zoo_fit, method, seed=0)
        keep = f.labels >= 0
        assert np.array_equal(f.predict(zoo_fit)[keep], f.labels[keep]), method


def test_degenerate_inputs():
    one = features(
        [synth.synth_record("base_pour", synth.variant("base_pour", np.random.default_rng(0)), 0)]
    )
    for method in METHODS:
        assert fit_clusters(one, method).labels.tolist() == [0]
    same = features([one_record() for _ in range(5)])
    for method in METHODS:
        assert set(fit_clusters(same, method).labels) == {0}, method
    with pytest.raises(ValueError, match="empty"):
        fit_clusters(features([]))
    with pytest.raises(ValueError, match="unknown clustering method"):
        fit_clusters(same, "dbscan")


def one_record():
    return synth.synth_record(
        "no_policy", {"onset": 2.0, "reach_x": 0.2, "effort": 0.02, "drift": 0.05, "spill": 0.0}, 3
    )


def test_nan_features_are_filled_not_fatal(zoo_fit):
    x = feature_matrix(zoo_fit)
    assert np.isfinite(x).all()
    never = zoo_fit["time_to_target"].isna().to_numpy()
    col = list(zoo_fit.columns.intersection(["time_to_target"]))
    assert never.any() and col
    from evorew.behaviour.cluster import CLUSTER_FEATURES

    j = CLUSTER_FEATURES.index("time_to_target")
    assert np.all(x[never, j] == zoo_fit.loc[never, "duration"])
    with pytest.raises(KeyError, match="lacks columns"):
        feature_matrix(zoo_fit.drop(columns=["twist"]))


@pytest.mark.parametrize("scaler, pca", [("standard", None), ("robust", 0.95)])
def test_the_fit_as_arrays_assigns_exactly_as_scikit_learn(zoo_fit, zoo_test, scaler, pca):
    """The saved form (plain arrays) maps features and assigns clusters with the arithmetic of
    the scikit-learn pipeline and mixture it was fitted with: the same floats, not just close."""
    from sklearn.decomposition import PCA
    from sklearn.mixture import GaussianMixture
    from sklearn.preprocessing import RobustScaler, StandardScaler

    from evorew.behaviour.cluster import FEATURE_WEIGHTS, GMM_REG_COVAR, gmm_log_prob

    fit = fit_clusters(zoo_fit, "gmm", k=4, seed=0, scaler=scaler, pca=pca)
    x_fit, x_new = feature_matrix(zoo_fit), feature_matrix(zoo_test)
    w = np.array([FEATURE_WEIGHTS.get(c, 1.0) for c in fit.columns])
    sk = (StandardScaler() if scaler == "standard" else RobustScaler()).fit(x_fit)
    z_fit = sk.transform(x_fit) * w
    if pca is not None:
        p = PCA(n_components=pca, svd_solver="full").fit(z_fit)
        z_new = p.transform(sk.transform(x_new) * w)
    else:
        z_new = sk.transform(x_new) * w
    assert np.array_equal(fit.space.transform(x_new), z_new)
    g = GaussianMixture(
        4, covariance_type="diag", n_init=30, random_state=0, reg_covar=GMM_REG_COVAR
    )
    g.fit(fit.space.transform(x_fit))
    params = {
        "weights": g.weights_,
        "means": g.means_,
        "precisions_cholesky": g.precisions_cholesky_,
    }
    assert np.array_equal(gmm_log_prob(z_new, params), g._estimate_weighted_log_prob(z_new))
    assert np.array_equal(np.argmax(gmm_log_prob(z_new, params), 1), g.predict(z_new))


def test_kmeans_assigns_the_nearest_centre_as_scikit_learn(zoo_fit, zoo_test):
    from sklearn.cluster import KMeans

    fit = fit_clusters(zoo_fit, "kmeans", k=5, seed=0)
    km = KMeans(5, n_init=10, random_state=0).fit(fit.space.transform(feature_matrix(zoo_fit)))
    z = fit.embed(zoo_test)
    assert np.array_equal(fit.params["centers"], km.cluster_centers_)
    want = np.array([fit.mapping[int(r)] for r in km.predict(z)])
    assert np.array_equal(fit.predict(zoo_test), want)
