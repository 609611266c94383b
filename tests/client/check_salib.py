"""SALib on the same samples: the first-order and total Sobol indices a Saltelli study
reports in summary.json against SALib's `sobol.analyze` of the study's own outputs
(points.csv, in the design's order).

Usage: check_salib.py RESULT_FOLDER
Prints one line `ok: ...` or exits non-zero naming the first mismatch.
"""

import csv
import json
import sys

import numpy as np
from SALib.analyze import sobol

TOLERANCE = 1e-9

# The bootstrap intervals come from different random resamples (ours: 200 with a fixed
# seed; SALib's: numpy's), so they agree only statistically: within this factor.
CONF_FACTOR = 1.5


def main(folder):
    with open(f"{folder}/summary.json") as f:
        report = json.load(f)["design"]["sobol"]
    keys = report["keys"]
    with open(f"{folder}/points.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    problem = {"num_vars": len(keys), "names": keys, "bounds": [[0.0, 1.0]] * len(keys)}
    checked = []
    for output in ("flutter_speed_m_s", "lco_onset_min_m_s"):
        ours = report[output]
        if "not_computed" in ours:
            continue
        y = np.array([float(r[output]) for r in rows])
        theirs = sobol.analyze(problem, y, calc_second_order=False, num_resamples=200, seed=1)
        for name, salib in (("first_order", "S1"), ("total", "ST")):
            diff = np.max(np.abs(np.array(ours[name]) - theirs[salib]))
            if not diff <= TOLERANCE:
                sys.exit(f"SALib check failed: {output} {name} {ours[name]} against SALib {list(theirs[salib])}")
            conf, salib_conf = np.array(ours[name + "_conf"]), np.asarray(theirs[salib + "_conf"])
            ratio = conf / np.maximum(salib_conf, 1e-300)
            if not np.all((salib_conf == 0) & (conf == 0) | (ratio <= CONF_FACTOR) & (ratio >= 1 / CONF_FACTOR)):
                sys.exit(f"SALib check failed: {output} {name}_conf {conf.tolist()} against SALib {salib_conf.tolist()}")
        checked.append(
            f"{output} S1 {np.round(theirs['S1'], 4).tolist()} +- {np.round(theirs['S1_conf'], 4).tolist()}"
            f" ST {np.round(theirs['ST'], 4).tolist()}"
        )
    if not checked:
        sys.exit("SALib check failed: the study computed no Sobol indices to check")
    print("ok: " + "; ".join(checked))


if __name__ == "__main__":
    main(sys.argv[1])
