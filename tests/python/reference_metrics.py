"""Independent reference computations for the metric cross-checks in tests/reference.rs.

Reads one JSON document of cases on stdin, writes the reference results as JSON on stdout.
- detection: a direct re-statement of ActivityNet's Evaluation/eval_detection.py
  (compute_average_precision_detection + interpolated_prec_rec + segment_iou), with the
  one documented difference that sorts are stable (`kind="stable"`), so ties are ordered
  the way narrated documents them (scores: input order; tIoU: earlier ground truth).
- assignment: scipy.optimize.linear_sum_assignment.
- js: scipy.spatial.distance.jensenshannon (natural log) squared, on ε-smoothed counts.
- f1: sklearn.metrics accuracy_score / f1_score(average="macro", zero_division=0).
"""
import json
import sys

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import jensenshannon
from sklearn.metrics import accuracy_score, f1_score


def segment_iou(target, candidates):
    tt1 = np.maximum(target[0], candidates[:, 0])
    tt2 = np.minimum(target[1], candidates[:, 1])
    inter = (tt2 - tt1).clip(0)
    union = (candidates[:, 1] - candidates[:, 0]) + (target[1] - target[0]) - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = inter.astype(float) / union
    return np.where(union > 0, iou, 0.0)


def interpolated_prec_rec(prec, rec):
    mprec = np.hstack([[0], prec, [0]])
    mrec = np.hstack([[0], rec, [1]])
    for i in range(len(mprec) - 1)[::-1]:
        mprec[i] = max(mprec[i], mprec[i + 1])
    idx = np.where(mrec[1::] != mrec[0:-1])[0] + 1
    return float(np.sum((mrec[idx] - mrec[idx - 1]) * mprec[idx]))


def ap_detection(gt, pred, thresholds):
    npos = len(gt)
    ap = np.zeros(len(thresholds))
    if len(pred) == 0:
        return ap.tolist()
    lock_gt = np.ones((len(thresholds), npos)) * -1
    scores = np.array([p["score"] for p in pred])
    order = np.argsort(-scores, kind="stable")
    tp = np.zeros((len(thresholds), len(pred)))
    fp = np.zeros((len(thresholds), len(pred)))
    for idx, pi in enumerate(order):
        p = pred[pi]
        this_gt = [(j, g) for j, g in enumerate(gt) if g["session"] == p["session"]]
        if not this_gt:
            fp[:, idx] = 1
            continue
        segs = np.array([[g["start"], g["end"]] for _, g in this_gt])
        tiou_arr = segment_iou(np.array([p["start"], p["end"]]), segs)
        tiou_sorted_idx = np.argsort(-tiou_arr, kind="stable")
        for tidx, thr in enumerate(thresholds):
            for jdx in tiou_sorted_idx:
                if tiou_arr[jdx] < thr:
                    fp[tidx, idx] = 1
                    break
                gidx = this_gt[jdx][0]
                if lock_gt[tidx, gidx] >= 0:
                    continue
                tp[tidx, idx] = 1
                lock_gt[tidx, gidx] = idx
                break
            if fp[tidx, idx] == 0 and tp[tidx, idx] == 0:
                fp[tidx, idx] = 1
    tp_c = np.cumsum(tp, axis=1)
    fp_c = np.cumsum(fp, axis=1)
    rec = tp_c / npos
    prec = tp_c / (tp_c + fp_c)
    return [interpolated_prec_rec(prec[t, :], rec[t, :]) for t in range(len(thresholds))]


def recall_at(gt, pred, thr):
    hit = 0
    for g in gt:
        segs = np.array([[p["start"], p["end"]] for p in pred if p["session"] == g["session"]])
        if len(segs) and (segment_iou(np.array([g["start"], g["end"]]), segs) >= thr).any():
            hit += 1
    return hit / len(gt)


def main():
    cases = json.load(sys.stdin)
    out = {"detection": [], "assignment": [], "js": [], "f1": []}
    for c in cases["detection"]:
        out["detection"].append(
            {"ap": ap_detection(c["gt"], c["pred"], c["tiou"]), "recall": [recall_at(c["gt"], c["pred"], t) for t in c["tiou"]]}
        )
    for cost in cases["assignment"]:
        cost = np.array(cost)
        r, c = linear_sum_assignment(cost)
        out["assignment"].append(float(cost[r, c].sum()))
    for p, q in cases["js"]:
        p = np.array(p) + 1e-8
        q = np.array(q) + 1e-8
        out["js"].append(float(jensenshannon(p, q) ** 2))
    for c in cases["f1"]:
        labels = list(range(c["n"]))
        t, p = np.array(c["truth"]), np.array(c["pred"])
        mask = np.isin(t, c["held_out"])
        out["f1"].append(
            {
                "accuracy": float(accuracy_score(t, p)),
                "macro_f1": float(f1_score(t, p, labels=labels, average="macro", zero_division=0)),
                "held_out_accuracy": float(accuracy_score(t[mask], p[mask])),
                "held_out_macro_f1": float(f1_score(t[mask], p[mask], labels=c["held_out"], average="macro", zero_division=0)),
            }
        )
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
