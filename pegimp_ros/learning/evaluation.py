"""Peg-stratified cross-validation: the paper's recipe, gradient boosting and ours, same folds.

Folds are stratified by peg and success label. Metrics are computed on the pooled out-of-fold
predictions (every row predicted once, by the model that did not see it), per peg and pooled;
the pooled ROC-AUC and average precision are also given as mean and spread over folds.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, Final

import numpy as np

from pegimp_ros.core.impedance import PEGS
from pegimp_ros.core.paper_data import PaperTrials
from pegimp_ros.learning.metrics import score

METHODS: Final = ("paper", "boosting", "pegimp")


def _predict_network(network: Any, trials: PaperTrials) -> np.ndarray:
    from pegimp_ros.learning.pegnet import PegNet

    if not isinstance(network, PegNet):
        return network.predict(trials.x)
    probability = np.empty(len(trials))
    for peg in np.unique(trials.peg):
        rows = trials.peg == peg
        probability[rows] = network.predict(str(peg), trials.x[rows])
    return probability


def _fit_boosting(train: PaperTrials, seed: int) -> Callable[[PaperTrials], np.ndarray]:
    from sklearn.ensemble import HistGradientBoostingClassifier

    def features(t: PaperTrials) -> np.ndarray:
        return np.column_stack([t.x, [PEGS.index(p) for p in t.peg]])

    model = HistGradientBoostingClassifier(categorical_features=[8], random_state=seed)
    model.fit(features(train), train.success)
    return lambda t: model.predict_proba(features(t))[:, 1]


def report_metrics(trials: PaperTrials, probability: np.ndarray) -> dict[str, dict[str, float]]:
    """Metrics per peg and pooled for one set of predictions."""
    result = {"pooled": score(probability, trials.success)}
    for peg in PEGS:
        rows = trials.peg == peg
        if rows.any():
            result[peg] = score(probability[rows], trials.success[rows])
    return result


def cross_validate(trials: PaperTrials, *, folds: int = 5, seed: int = 0,
                   paper_epochs: int = 8192, methods: tuple[str, ...] = METHODS,
                   progress: bool = True) -> dict[str, Any]:
    """Run the comparison; returns a JSON-ready report."""
    from sklearn.model_selection import StratifiedKFold

    from pegimp_ros.learning.training import fit

    strata = np.array([PEGS.index(p) for p in trials.peg]) * 2 + trials.success
    splitter = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
    predictions = {m: np.full(len(trials), np.nan) for m in methods}
    fold_scores: dict[str, list[dict[str, float]]] = {m: [] for m in methods}
    seconds: dict[str, float] = {m: 0.0 for m in methods}
    for fold, (train_rows, test_rows) in enumerate(splitter.split(trials.x, strata)):
        train, test = trials.select(train_rows), trials.select(test_rows)
        for method in methods:
            start = time.perf_counter()
            if method == "boosting":
                probability = _fit_boosting(train, seed)(test)
            else:
                epochs = paper_epochs if method == "paper" else None
                network, _ = fit(train, method, seed=seed + fold, epochs=epochs,
                                 progress=progress)
                probability = _predict_network(network, test)
            seconds[method] += time.perf_counter() - start
            predictions[method][test_rows] = probability
            fold_scores[method].append(score(probability, test.success))
            if progress:
                s = fold_scores[method][-1]
                print(f"fold {fold + 1}/{folds} {method:8s} roc_auc {s['roc_auc']:.4f} "
                      f"ap {s['average_precision']:.4f} ece {s['ece']:.4f} "
                      f"({time.perf_counter() - start:.1f} s)", file=sys.stderr, flush=True)
    report: dict[str, Any] = {
        "folds": folds, "seed": seed, "rows": len(trials), "paper_epochs": paper_epochs,
        "stratified_by": "peg and success", "methods": {}}
    for method in methods:
        aucs = [s["roc_auc"] for s in fold_scores[method]]
        aps = [s["average_precision"] for s in fold_scores[method]]
        report["methods"][method] = {
            "out_of_fold": report_metrics(trials, predictions[method]),
            "fold_roc_auc": {"mean": float(np.mean(aucs)), "std": float(np.std(aucs))},
            "fold_average_precision": {"mean": float(np.mean(aps)), "std": float(np.std(aps))},
            "fold_ece_mean": float(np.mean([s["ece"] for s in fold_scores[method]])),
            "train_seconds_total": round(seconds[method], 1),
        }
    return report


def format_table(report: dict[str, Any]) -> str:
    """Markdown table of a cross-validation report (pooled and per peg)."""
    lines = ["| method | scope | ROC-AUC | AP | P@50 | P@100 | accuracy | ECE |",
             "|---|---|---|---|---|---|---|---|"]
    for method, result in report["methods"].items():
        for scope, m in result["out_of_fold"].items():
            lines.append(
                f"| {method} | {scope} | {m['roc_auc']:.4f} | {m['average_precision']:.4f} | "
                f"{m['precision_at_50']:.2f} | {m['precision_at_100']:.2f} | "
                f"{m['accuracy']:.4f} | {m['ece']:.4f} |")
    return "\n".join(lines)
