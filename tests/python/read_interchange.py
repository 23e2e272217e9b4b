"""Reads an EAF (and a TextGrid, when given) with pympi-ling, an independent reader, and
prints JSON."""
import json
import sys

import pympi

eaf = pympi.Elan.Eaf(sys.argv[1])
out = {
    "eaf_tiers": sorted(eaf.get_tier_names()),
    "eaf": {t: sorted(eaf.get_annotation_data_for_tier(t)) for t in eaf.get_tier_names()},
    "media": [m.get("MEDIA_URL") for m in eaf.media_descriptors],
}
if "taxonomy" in eaf.get_controlled_vocabulary_names():
    out["cv"] = sorted(v for _, (vals, _) in eaf.get_cv_entries("taxonomy").items() for v in [vals[0][0]])
if len(sys.argv) > 2:
    tg = pympi.Praat.TextGrid(sys.argv[2])
    out["tg_tiers"] = sorted(t.name for t in tg.get_tiers())
    out["tg"] = {t.name: [list(i) for i in t.get_all_intervals() if i[2]] for t in tg.get_tiers()}
json.dump(out, sys.stdout)
