"""Cohen's kappa of two label sequences (stdin JSON {"a": [...], "b": [...]}) by scikit-learn."""
import json
import sys

from sklearn.metrics import cohen_kappa_score

d = json.load(sys.stdin)
print(repr(float(cohen_kappa_score(d["a"], d["b"]))))
