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
import zarr


def fail(message):
    sys.exit(f"store check failed: {message}")


def parse_cell(text):
    return math.nan if text == "" else float(text)


def same(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


def main(store, table):
    # Every array's chunks are checksummed: zarr-python itself checks the crc32c.
    group = zarr.open_group(store, mode="r")
    for name, array in group.arrays():
        codecs = [type(c).__name__ for c in array.metadata.codecs]
        if not codecs or codecs[-1] != "Crc32cCodec":
            fail(f"array {name}: its codecs {codecs} do not end in crc32c")
    ds = xr.open_zarr(store)
    with open(table, newline="") as f:
        rows = list(csv.DictReader(f))
    header = list(rows[0].keys())
    columns = header[2 : header.index("class")]
    dims = ds["class"].dims
    # A design's sampled keys are coordinates along `sample` (CF `coordinates`), each a
    # column after `sample` in the tables.
    # (xarray moves the attribute into the variable's encoding when it decodes it.)
    sampled = ds["class"].encoding.get("coordinates", ds["class"].attrs.get("coordinates", "")).split()
    expected = [c for d in dims[2:] for c in ([d, *sampled] if d == "sample" else [d])]
    if dims[:2] != ("speed_m_s", "beta0_rad") or columns != expected:
        fail(f"class has dims {dims} and coordinates {sampled}, instances.csv has columns {columns}")
    for key in sampled:
        if ds[key].dims != ("sample",) or key not in ds.coords:
            fail(f"sampled key {key} is not a coordinate along sample")
    for d in dims:
        if d not in ds.coords:
            fail(f"no coordinate {d}")
        for attr in ("units", "long_name"):
            if attr not in ds[d].attrs:
                fail(f"coordinate {d} has no {attr}")
    for d in ds.sizes:
        if d not in ds.coords or "long_name" not in ds[d].attrs:
            fail(f"dimension {d} has no coordinate with a long_name")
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
        elif values.dtype.kind == "u":
            index[d] = {int(v): k for k, v in enumerate(values)}
        else:
            index[d] = {str(v): k for k, v in enumerate(values)}
    loaded = {name: ds[name].values for name in ("class", "duration_s", "beta_max_rad", "beta_rms_rad",
                                                 "poincare_count", "envelope_growth_per_s")}
    counts = (~np.isnan(ds["poincare_beta_rad"].values)).sum(axis=-1)
    for r, row in enumerate(rows):
        at = []
        for d in dims:
            kind = ds[d].values.dtype.kind
            key = float(row[d]) if kind == "f" else int(row[d]) if kind == "u" else row[d]
            if key not in index[d]:
                fail(f"row {r}: {d} = {row[d]} is not a coordinate value")
            at.append(index[d][key])
        at = tuple(at)
        for key in sampled:
            if float(ds[key].values[at[dims.index("sample")]]) != float(row[key]):
                fail(f"row {r}: {key} {ds[key].values[at[dims.index('sample')]]} against {row[key]}")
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
