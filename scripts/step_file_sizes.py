#!/usr/bin/env python3
"""Every dataset of a pfem state file with the bytes it takes in the file.

Usage: step_file_sizes.py FILE [OTHER]   (a Markdown table on stdout)

One row per HDF5 *object*: a dataset with several names (the VTKHDF view's
hard links to the state's datasets) is one row, under its name outside
/VTKHDF, with the other names after it. Columns: shape, type, storage
(contiguous, deflate = chunked with shuffle + deflate, virtual = an HDF5
virtual dataset with no bytes of its own), the bytes it occupies in the
file (`H5Dget_storage_size`), and with OTHER the same for that file (e.g.
the same step written by another pfem) and the ratio. The last rows are
the sum over the datasets and the file size. Used for
docs/benchmarks-step.md, section "The step file".
"""

import os
import sys

import h5py


def objects(path):
    """{first name: (shape, dtype, storage kind, bytes, other names)} of every dataset."""
    names = {}
    info = {}
    with h5py.File(path, "r") as h:
        def visit(name, _link):
            o = h.get(name)
            if not isinstance(o, h5py.Dataset):
                return
            key = h5py.h5o.get_info(o.id).addr
            names.setdefault(key, []).append(name)
            if o.is_virtual:
                kind = "virtual"
            elif o.chunks is not None:
                kind = "deflate" if o.compression else "chunked"
            else:
                kind = "contiguous"
            info[key] = (o.shape, o.dtype.str.lstrip("|"), kind, o.id.get_storage_size())
        h.visititems_links(visit)
    out = {}
    for key, ns in names.items():
        ns.sort(key=lambda n: (n.startswith("VTKHDF"), n))
        out["/" + ns[0]] = info[key] + (["/" + n for n in ns[1:]],)
    return out


def main():
    files = sys.argv[1:3]
    if not files:
        sys.exit(__doc__)
    tabs = [objects(f) for f in files]
    keys = sorted(tabs[0], key=lambda k: (-tabs[0][k][3], k))
    if len(tabs) > 1:
        keys += sorted((k for k in tabs[1] if k not in tabs[0]), key=lambda k: (-tabs[1][k][3], k))
    head = "| dataset | shape | type | storage | bytes |"
    rule = "|---|---|---|---|---:|"
    if len(tabs) > 1:
        head += " storage (other) | bytes (other) | ratio |"
        rule += "---|---:|---:|"
    print(head)
    print(rule)
    for k in keys:
        a = tabs[0].get(k)
        b = tabs[1].get(k) if len(tabs) > 1 else None
        ref = a or b
        name = k + (f" (= {', '.join(ref[4])})" if ref[4] else "")
        row = f"| `{name}` | {ref[0]} | {ref[1]} | {a[2] if a else '-'} | {a[3] if a else 0:,} |"
        if len(tabs) > 1:
            ratio = f"{b[3] / a[3]:.3f}" if a and b and a[3] else "-"
            row += f" {b[2] if b else '-'} | {b[3] if b else 0:,} | {ratio} |"
        print(row)
    sums = [sum(v[3] for v in t.values()) for t in tabs]
    sizes = [os.path.getsize(f) for f in files]
    extra = "" if len(tabs) == 1 else f" | | {sums[1]:,} | {sums[1] / sums[0]:.3f} |"
    print(f"| **all datasets** | | | | {sums[0]:,}{extra}")
    extra = "" if len(tabs) == 1 else f" | | {sizes[1]:,} | {sizes[1] / sizes[0]:.3f} |"
    print(f"| **file** | | | | {sizes[0]:,}{extra}")


if __name__ == "__main__":
    main()
