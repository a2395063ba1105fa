"""Print how well automatic labelling recovers the scripted skill zoo's behaviours.

    python benchmarks/label_quality.py --n 10 --fit-seed 0 --test-seed 1 [--cache DIR]
    python benchmarks/label_quality.py --n 10 --fit-seed 2 --test-seed 3 --widen 0.5
    python benchmarks/label_quality.py --synthetic      # the test suite's synthetic zoo

Fits a label model per clustering method on one zoo split and scores it on a disjoint split
(ARI of clusters and labels vs true behaviour, name accuracy, silhouette, seed stability), and
scores a model fitted on the test split itself (``own``: how ``evorew label`` fits one per run).
``--widen W`` draws both splits from the zoo's ranges widened by W x their width on each side
(``evorew.behaviour.quality.widened_ranges``). ``--cache DIR`` keeps the simulated zoo episodes
so later runs skip the simulation.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from evorew.behaviour.cluster import METHODS
from evorew.behaviour.quality import quality, zoo_split
from evorew.pour.episode import EpisodeRecord


def split(n: int, seed: int, widen: float, cache: Path | None, synthetic: bool):
    """(items, true_label) for one split, simulated (or read from ``cache``)."""
    if synthetic:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "behaviour"))
        import synth

        return synth.synth_zoo(n, seed), synth.TRUE_LABEL
    from evorew.pour import zoo

    folder = cache / f"zoo_n{n}_seed{seed}_widen{widen:g}" if cache else None
    if folder and (folder / "index.json").is_file():
        index = json.loads((folder / "index.json").read_text())
        items = [(b, p, EpisodeRecord.load(folder / f)) for b, p, f in index]
        return items, zoo.TRUE_LABEL
    t0 = time.perf_counter()
    items = zoo_split(n, seed, widen)
    print(f"simulated {len(items)} zoo episodes (seed {seed}) in {time.perf_counter() - t0:.1f} s")
    if folder:
        index = []
        for i, (b, p, r) in enumerate(items):
            r.save(folder / f"episode_{i:03d}.npz")
            index.append((b, p, f"episode_{i:03d}.npz"))
        (folder / "index.json").write_text(json.dumps(index, default=str))
    return items, zoo.TRUE_LABEL


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=10, help="variants per behaviour per split")
    ap.add_argument("--fit-seed", type=int, default=0)
    ap.add_argument("--test-seed", type=int, default=1)
    ap.add_argument(
        "--widen", type=float, default=0.0, help="widen the zoo's ranges by this x their width"
    )
    ap.add_argument("--method", choices=(*METHODS, "all"), default="all")
    ap.add_argument("--cache", type=Path, default=None, help="folder to keep zoo episodes in")
    ap.add_argument("--synthetic", action="store_true", help="use tests/behaviour/synth.py")
    args = ap.parse_args(argv)
    fit_set, truth = split(args.n, args.fit_seed, args.widen, args.cache, args.synthetic)
    test_set, _ = split(args.n, args.test_seed, args.widen, args.cache, args.synthetic)
    print(
        f"fit split: {len(fit_set)} episodes (seed {args.fit_seed}); "
        f"test split: {len(test_set)} episodes (seed {args.test_seed}); ranges widened by "
        f"{args.widen:g}"
    )
    methods = METHODS if args.method == "all" else (args.method,)
    print("test split; ARI of clusterer clusters / named groups (pour split by speed) / labels vs")
    print("true behaviour; names = share named right; stab = ARI between fits with seeds 0 and 1")
    print("(groups / clusters); own = a model fitted on the test split itself (per run)")
    print(
        f"{'method':<8} {'k':>3} {'ARI clu':>8} {'ARI grp':>8} {'ARI lab':>8} {'names':>6} "
        f"{'silh':>6} {'stab g/c':>10} {'own ARI lab':>11} {'own names':>9}"
    )
    for m in methods:
        t0 = time.perf_counter()
        q = quality(fit_set, test_set, truth, method=m)
        t, own = q["test"], q["test_own"]
        print(
            f"{m:<8} {q['k']:>3} {t['ari_cluster']:>8.3f} {t['ari_group']:>8.3f} "
            f"{t['ari_label']:>8.3f} {t['name_accuracy']:>6.1%} {t['silhouette']:>6.3f} "
            f"{q['stability_ari']:>5.3f}/{q['stability_ari_cluster']:.3f} "
            f"{own['ari_label']:>11.3f} {own['name_accuracy']:>9.1%}"
            f"  fit-split names {q['fit']['name_accuracy']:.1%}, excluded {t['n_excluded']}, "
            f"{time.perf_counter() - t0:.1f} s"
        )
        print(f"         speed: {q['speed']}")
        per = {k[9:]: v for k, v in t.items() if k.startswith("accuracy_")}
        print("         per behaviour: " + ", ".join(f"{k} {v:.0%}" for k, v in per.items()))
        print("         clusters: " + ", ".join(f"{k}={v}" for k, v in q["names"].items()))


if __name__ == "__main__":
    main()
