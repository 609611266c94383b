"""A real client of a sweep's store: opens it with xarray and checks its dimensions,
coordinates, attributes and every instance's values against the sweep's instances.csv.

Usage: check_store.py STORE INSTANCES_CSV
Prints one line `ok: N instances, dims ...` or exits non-zero naming the first mismatch.
"""

import csv
import math
import sys

import numpy as np
import xarray as xr


def fail(message):
    sys.exit(f"store check failed: {message}")


def parse_cell(text):
    return math.nan if text == "" else float(text)


def same(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


def main(store, table):
    ds = xr.open_zarr(store)
    with open(table, newline="") as f:
        rows = list(csv.DictReader(f))
    header = list(rows[0].keys())
    axes = header[2 : header.index("class")]
    dims = ("speed_m_s", "beta0_rad", *axes)
    if ds["class"].dims != dims:
        fail(f"class has dims {ds['class'].dims}, instances.csv says {dims}")
    for d in dims:
        if d not in ds.coords:
            fail(f"no coordinate {d}")
        for attr in ("units", "long_name"):
            if attr not in ds[d].attrs:
                fail(f"coordinate {d} has no {attr}")
    if ds["speed_m_s"].attrs["units"] != "m/s" or ds["beta0_rad"].attrs["units"] != "rad":
        fail("speed and beta0 units")
    for attr in ("config_toml", "wingsweep_version", "device", "dt_s", "transient_s", "duration_s"):
        if attr not in ds.attrs:
            fail(f"no global attribute {attr}")
    if "[sweep]" not in ds.attrs["config_toml"]:
        fail("config_toml holds no [sweep] table")
    meanings = ds["class"].attrs["flag_meanings"].split()
    if list(ds["class"].attrs["flag_values"]) != list(range(len(meanings))):
        fail("class flag_values do not number its flag_meanings")
    size = int(np.prod([ds.sizes[d] for d in dims]))
    if size != len(rows):
        fail(f"{size} grid cells, {len(rows)} rows")
    if ds["poincare_beta_rad"].dims != (*dims, "poincare"):
        fail(f"poincare_beta_rad dims {ds['poincare_beta_rad'].dims}")

    # One lookup table per dimension: the CSV's text of a coordinate to its index.
    index = {}
    for d in dims:
        values = ds[d].values
        if values.dtype.kind == "f":
            index[d] = {float(v): k for k, v in enumerate(values)}
        else:
            index[d] = {str(v): k for k, v in enumerate(values)}
    loaded = {name: ds[name].values for name in ("class", "duration_s", "beta_max_rad", "beta_rms_rad",
                                                 "poincare_count", "envelope_growth_per_s")}
    counts = (~np.isnan(ds["poincare_beta_rad"].values)).sum(axis=-1)
    for r, row in enumerate(rows):
        at = []
        for d in dims:
            key = float(row[d]) if ds[d].values.dtype.kind == "f" else row[d]
            if key not in index[d]:
                fail(f"row {r}: {d} = {row[d]} is not a coordinate value")
            at.append(index[d][key])
        at = tuple(at)
        if meanings[loaded["class"][at]] != row["class"]:
            fail(f"row {r}: class {meanings[loaded['class'][at]]} against {row['class']}")
        for name in ("duration_s", "beta_max_rad", "beta_rms_rad", "envelope_growth_per_s"):
            if not same(float(loaded[name][at]), parse_cell(row[name])):
                fail(f"row {r}: {name} {loaded[name][at]} against {row[name]}")
        if int(loaded["poincare_count"][at]) != int(row["poincare_count"]):
            fail(f"row {r}: poincare_count")
        kept = min(int(row["poincare_count"]), ds.sizes["poincare"])
        if int(counts[at]) != kept:
            fail(f"row {r}: {counts[at]} kept Poincare points, expected {kept}")
    print(f"ok: {len(rows)} instances, dims {', '.join(dims)}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
