#!/usr/bin/python3
"""Writes the malformed-input corpus of the sweep (tests/fuzz/sweep.py) into one folder.

Every format starts from a small valid base file built here (nibabel writes the NIfTI, MGH,
FreeSurfer and GIFTI bases, pydicom the DICOM slices; the others are packed by hand from their
specifications). Each base is then damaged: truncated at every header boundary and at seeded
random points, header fields set to NaN, infinities, zero, negative and huge values, dimension
products far beyond the file, counts beyond the data, absolute and `..` data-file paths, and
seeded random byte flips. The same seed always gives the same bytes.

    /usr/bin/python3 tests/fuzz/make_corpus.py OUT_DIR [--seed N] [--list-formats]

OUT_DIR/manifest.json lists the cases: {"id", "format", "kind" (image|mesh), "mutation",
"path" (what the CLI is given, relative to OUT_DIR), "files", "expect"}. "expect" is
"ok" for a valid control (the command must succeed), "error" for input that must be refused, and
"either" where refusing and reading are both right (a flip that may hit an unused byte, an
ambiguous optional field); the sweep checks crashes, hangs, messages and outputs for all three.
OUT_DIR/refs/ holds a valid image and mesh for the commands that take two inputs.
"""

import argparse
import base64
import gzip
import io
import json
import math
import os
import random
import re
import shutil
import struct
import sys
import time
import zlib

import numpy as np

NAN = float("nan")
INF = float("inf")
SEED = 20261224
MAX_CASE_BYTES = 64 * 1024

# Tetrahedron with outward (counter-clockwise seen from outside) faces.
TETRA_POINTS = [(0.0, 0.0, 0.0), (10.0, 0.0, 0.0), (0.0, 10.0, 0.0), (0.0, 0.0, 10.0)]
TETRA_FACES = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]


def gz(data):
    """Deterministic gzip (mtime 0)."""
    return gzip.compress(data, compresslevel=6, mtime=0)


class Corpus:
    def __init__(self, root, seed):
        self.root = root
        self.seed = seed
        self.cases = []
        self.counts = {}
        os.makedirs(os.path.join(root, "cases"), exist_ok=True)
        os.makedirs(os.path.join(root, "outside"), exist_ok=True)

    def rng(self, name):
        return random.Random(f"{self.seed}-{name}")

    def outside(self, name, data):
        """A file outside every case folder (what `..` and absolute data paths point to)."""
        path = os.path.join(self.root, "outside", name)
        with open(path, "wb") as f:
            f.write(data)
        return path

    def add(self, fmt, kind, mutation, files, main, expect="error"):
        """files: {relative name: bytes}; main: the name given to the CLI (a file or a folder)."""
        assert expect in ("ok", "error", "either"), expect
        slug = re.sub(r"[^A-Za-z0-9_.+-]", "_", mutation)[:60]
        cid = f"{len(self.cases):04d}_{fmt}_{slug}"
        folder = os.path.join(self.root, "cases", cid)
        os.makedirs(folder)
        total = 0
        for name, data in files.items():
            p = os.path.join(folder, name)
            os.makedirs(os.path.dirname(p), exist_ok=True)
            if data is None:  # an empty folder
                os.makedirs(p, exist_ok=True)
                continue
            with open(p, "wb") as f:
                f.write(data)
            total += len(data)
        assert total <= MAX_CASE_BYTES, (cid, total)
        rel = lambda n: os.path.join("cases", cid, n)
        self.cases.append({
            "id": cid, "format": fmt, "kind": kind, "mutation": mutation,
            "path": rel(main), "files": [rel(n) for n in files], "expect": expect,
        })
        self.counts[fmt] = self.counts.get(fmt, 0) + 1

    def single(self, fmt, kind, ext, mutation, data, expect="error"):
        name = f"{fmt}{ext}"
        self.add(fmt, kind, mutation, {name: data}, name, expect)

    def truncations(self, fmt, kind, ext, data, boundaries, n_random=2, wrap=None, either_from=None):
        """The base cut at every boundary and at seeded random points. A cut that removes only
        trailing blanks, or lies at or after `either_from` (an optional trailer), may be read."""
        rng = self.rng(f"trunc-{fmt}")
        cuts = set(b for b in boundaries if 0 <= b < len(data))
        cuts.add(len(data) - 1)
        for _ in range(n_random):
            cuts.add(rng.randrange(0, len(data)))
        for c in sorted(cuts):
            d = data[:c]
            tolerant = not data[c:].strip() or (either_from is not None and c >= either_from)
            self.single(fmt, kind, ext, f"trunc_{c}", wrap(d) if wrap else d,
                        "either" if tolerant else "error")

    def flips(self, fmt, kind, ext, data, n, region=None, wrap=None):
        """n variants with 1..8 seeded random bytes replaced (within region = (lo, hi))."""
        rng = self.rng(f"flip-{fmt}")
        lo, hi = region if region else (0, len(data))
        hi = min(hi, len(data))
        for i in range(n):
            d = bytearray(data)
            for _ in range(rng.randint(1, 8)):
                d[rng.randrange(lo, hi)] = rng.randrange(256)
            d = bytes(d)
            self.single(fmt, kind, ext, f"flip_{i}", wrap(d) if wrap else d, expect="either")


def patched(data, offset, fmt, value):
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, *(value if isinstance(value, tuple) else (value,)))
    return bytes(b)


# ----------------------------------------------------------------------------------------------
# NIfTI-1 and NIfTI-2

def base_array(dtype=np.int16):
    return np.arange(120, dtype=dtype).reshape(4, 5, 6, order="F")


def base_affine():
    a = np.diag([2.0, 3.0, 4.0, 1.0])
    a[:3, 3] = [10.0, 20.0, 30.0]
    return a


def nifti_bytes(version, endian="<", arr=None):
    import nibabel as nib
    arr = base_array() if arr is None else arr
    cls_h, cls_i = ((nib.Nifti1Header, nib.Nifti1Image) if version == 1
                    else (nib.Nifti2Header, nib.Nifti2Image))
    hdr = cls_h(endianness=endian)
    hdr.set_data_dtype(arr.dtype)
    img = cls_i(arr, base_affine(), hdr)
    img.set_qform(base_affine(), 1)
    img.set_sform(base_affine(), 1)
    b = img.to_bytes()
    # Unit scaling instead of nibabel's NaN ("no scaling"), so the base reads without a warning.
    if version == 1:
        b = patched(b, 112, endian + "ff", (1.0, 0.0))
    else:
        b = patched(b, 176, endian + "dd", (1.0, 0.0))
    hs, off = (348, 352) if version == 1 else (540, 544)
    assert struct.unpack_from(endian + "i", b, 0)[0] == hs
    assert len(b) == off + arr.nbytes, len(b)
    return b


N1_FIELDS = [0, 4, 14, 32, 36, 38, 39, 40, 56, 60, 64, 68, 70, 72, 74, 76, 108, 112, 116, 120, 122,
             123, 124, 128, 132, 136, 140, 144, 148, 228, 252, 254, 256, 260, 264, 268, 272, 276,
             280, 296, 312, 328, 344, 348, 352]
N2_FIELDS = [0, 4, 12, 14, 16, 80, 88, 96, 104, 168, 176, 224, 232, 240, 320, 344, 348, 352, 400,
             432, 464, 496, 500, 504, 508, 524, 540, 544]


def gen_nifti1(c):
    fmt, K, E = "nifti1", "image", ".nii"
    base = nifti_bytes(1)
    c.single(fmt, K, E, "valid", base, "ok")
    c.single(fmt, K, E, "valid_big_endian", nifti_bytes(1, ">"), "ok")
    c.single(fmt, K, E, "valid_float32", nifti_bytes(1, arr=base_array(np.float32)), "ok")
    c.single(fmt, K, E, "valid_uint8", nifti_bytes(1, arr=base_array(np.uint8)), "ok")
    c.single(fmt, K, E, "valid_vox_offset_368",
             patched(base[:352], 108, "<f", 368.0) + bytes(16) + base[352:], "ok")
    c.single(fmt, K, E, "valid_slope0_inter5", patched(base, 112, "<ff", (0.0, 5.0)), "ok")
    c.single(fmt, K, E, "valid_slopeNaN", patched(base, 112, "<ff", (NAN, 5.0)), "ok")
    c.single(fmt, K, E, "valid_slope2_inter-1", patched(base, 112, "<ff", (2.0, -1.0)), "ok")
    c.single(fmt, K, E, "slope2_interInf", patched(base, 112, "<ff", (2.0, INF)))
    c.single(fmt, K, E, "slope2_interNaN", patched(base, 112, "<ff", (2.0, NAN)))
    c.truncations(fmt, K, E, base, N1_FIELDS + [350, 353, 472])
    # dim
    for i, v in [(0, 0), (0, -1), (0, 8), (0, 255), (1, 0), (1, -1), (1, -32768), (2, 0),
                 (3, -6), (1, 32767), (4, 0), (4, -1), (4, 32767)]:
        b = base
        if i == 4:
            b = patched(b, 40, "<h", 4)
        c.single(fmt, K, E, f"dim{i}_{v}", patched(b, 40 + 2 * i, "<h", v))
    c.single(fmt, K, E, "dims_32767_cubed", patched(base, 42, "<hhh", (32767, 32767, 32767)))
    c.single(fmt, K, E, "dims7_all_32767", patched(base, 40, "<8h", (7,) + (32767,) * 7))
    c.single(fmt, K, E, "dim4_2_short", patched(base, 40, "<5h", (4, 4, 5, 6, 2)))
    c.single(fmt, K, E, "dim0_2_valid_2d", patched(base[:352], 40, "<4h", (2, 4, 5, 1)) + base[352:392],
             "either")
    # pixdim
    for i, v in [(1, NAN), (1, INF), (1, -INF), (1, 0.0), (1, -2.0), (2, NAN), (3, 0.0),
                 (0, NAN), (0, INF)]:
        c.single(fmt, K, E, f"pixdim{i}_{v}", patched(base, 76 + 4 * i, "<f", v))
    c.single(fmt, K, E, "pixdim0_0_qfac", patched(base, 76, "<f", 0.0), "either")
    c.single(fmt, K, E, "pixdim3_1e+38_finite", patched(base, 88, "<f", 1e38), "either")
    c.single(fmt, K, E, "pixdim0_2_qfac", patched(base, 76, "<f", 2.0), "either")
    # datatype / bitpix
    for dt in (0, 1, 3, 255, 32767, -4, 1536, 2048, 32, 128, 2304):
        c.single(fmt, K, E, f"datatype_{dt}", patched(base, 70, "<h", dt))
    c.single(fmt, K, E, "datatype16_short_data", patched(base, 70, "<hh", (16, 32)))
    c.single(fmt, K, E, "datatype64_short_data", patched(base, 70, "<hh", (64, 64)))
    c.single(fmt, K, E, "bitpix_mismatch", patched(base, 72, "<h", 8), "ok")
    # vox_offset
    for v in (0.0, 348.0, 351.0, 353.0, NAN, INF, -352.0, 1e30, 2.0 ** 31, 352.5, 600.0):
        c.single(fmt, K, E, f"vox_offset_{v}", patched(base, 108, "<f", v))
    # qform / sform
    for off, v, name in [(256, NAN, "quatern_b_NaN"), (260, INF, "quatern_c_Inf"),
                         (268, NAN, "qoffset_x_NaN"), (276, -INF, "qoffset_z_-Inf")]:
        b = patched(base, 254, "<h", 0)  # qform only
        c.single(fmt, K, E, name, patched(b, off, "<f", v))
    c.single(fmt, K, E, "quatern_bc_0.8", patched(patched(base, 254, "<h", 0), 256, "<ff", (0.8, 0.8)))
    for off, v, name in [(280, NAN, "srow_x0_NaN"), (292, NAN, "srow_x3_NaN"), (300, INF, "srow_y1_Inf"),
                         (324, -INF, "srow_z3_-Inf")]:
        b = patched(base, 252, "<h", 0)  # sform only
        c.single(fmt, K, E, name, patched(b, off, "<f", v))
    zero_s = patched(patched(base, 252, "<h", 0), 280, "<12f", (0.0,) * 12)
    c.single(fmt, K, E, "sform_singular", zero_s)
    shear = patched(patched(base, 252, "<h", 0), 284, "<f", 1.5)
    c.single(fmt, K, E, "sform_sheared_no_qform", shear)
    c.single(fmt, K, E, "sform_huge", patched(patched(base, 252, "<h", 0), 280, "<f", 1e38), "either")
    c.single(fmt, K, E, "qform_code_-1", patched(base, 252, "<h", -1), "either")
    c.single(fmt, K, E, "sform_code_999", patched(base, 254, "<h", 999), "either")
    c.single(fmt, K, E, "codes_zero", patched(base, 252, "<hh", (0, 0)), "ok")
    # magic / sizeof_hdr
    c.single(fmt, K, E, "magic_ni1_single", patched(base, 344, "4s", b"ni1\0"))
    c.single(fmt, K, E, "magic_none_analyze", patched(base, 344, "4s", b"\0\0\0\0"))
    c.single(fmt, K, E, "magic_garbage", patched(base, 344, "4s", b"xyz\0"))
    for v in (0, 347, 540, -348, 0x7FFFFFFF):
        c.single(fmt, K, E, f"sizeof_hdr_{v}", patched(base, 0, "<i", v))
    # extensions
    ext_ok = patched(base[:352], 108, "<f", 368.0)
    ext_ok = patched(ext_ok, 348, "<B", 1) + struct.pack("<ii", 16, 6) + bytes(8) + base[352:]
    c.single(fmt, K, E, "valid_extension_16", ext_ok, "ok")
    for esize, name in [(1000, "ext_size_past_data"), (13, "ext_size_not_16"), (-16, "ext_size_neg"),
                        (0, "ext_size_0"), (0x7FFFFFF0, "ext_size_huge")]:
        e = bytearray(ext_ok)
        struct.pack_into("<i", e, 352, esize)
        c.single(fmt, K, E, name, bytes(e), "either")
    c.single(fmt, K, E, "intent_genmatrix", patched(base, 68, "<h", 1004), "either")
    c.single(fmt, K, E, "extra_trailing_bytes", base + bytes(100), "either")
    c.flips(fmt, K, E, base, 12, region=(0, 352))
    c.flips(fmt + "_data", K, E, base, 4, region=(0, len(base)))


def gen_nifti1_gz(c):
    fmt, K, E = "nifti1gz", "image", ".nii.gz"
    base = nifti_bytes(1)
    zb = gz(base)
    c.single(fmt, K, E, "valid", zb, "ok")
    c.single(fmt, K, E, "valid_multi_member", gz(base[:200]) + gz(base[200:]), "either")
    for cut in (0, 2, 10, 20, len(zb) // 2):
        c.single(fmt, K, E, f"gz_cut_{cut}", zb[:cut])
    for cut in (len(zb) - 8, len(zb) - 4, len(zb) - 1):  # inside the trailer: the data are whole
        c.single(fmt, K, E, f"gz_trailer_cut_{cut}", zb[:cut], "either")
    for cut in (100, 348, 351, 352, 591):
        c.single(fmt, K, E, f"inner_trunc_{cut}", gz(base[:cut]))
    bad_crc = bytearray(zb)
    bad_crc[-8] ^= 0xFF
    c.single(fmt, K, E, "gz_bad_crc", bytes(bad_crc))
    bad_len = bytearray(zb)
    bad_len[-1] ^= 0x01
    c.single(fmt, K, E, "gz_bad_isize", bytes(bad_len), "either")
    c.single(fmt, K, E, "gz_trailing_garbage", zb + b"garbage!", "either")
    c.single(fmt, K, E, "not_gzip_at_all", base, "either")
    c.single(fmt, K, E, "dims_32767_cubed", gz(patched(base, 42, "<hhh", (32767, 32767, 32767))))
    c.single(fmt, K, E, "vox_offset_NaN", gz(patched(base, 108, "<f", NAN)))
    c.single(fmt, K, E, "pixdim1_NaN", gz(patched(base, 80, "<f", NAN)))
    # a small gzip that inflates far past what the header claims (a bomb, capped by the reader)
    c.single(fmt, K, E, "inflates_past_header", gz(base + bytes(4 * 1024 * 1024)))
    c.flips(fmt, K, E, zb, 8)


def gen_nifti2(c):
    fmt, K, E = "nifti2", "image", ".nii"
    base = nifti_bytes(2)
    c.single(fmt, K, E, "valid", base, "ok")
    c.single(fmt, K, E, "valid_big_endian", nifti_bytes(2, ">"), "ok")
    c.truncations(fmt, K, E, base, N2_FIELDS + [600])
    c.single(fmt, K, E, "dims_100000_cubed", patched(base, 24, "<qqq", (100000, 100000, 100000)))
    c.single(fmt, K, E, "dims_product_overflow", patched(base, 24, "<qqq", (2 ** 62, 2 ** 62, 4)))
    c.single(fmt, K, E, "dim1_-4", patched(base, 24, "<q", -4))
    c.single(fmt, K, E, "dim1_0", patched(base, 24, "<q", 0))
    c.single(fmt, K, E, "dim0_9", patched(base, 16, "<q", 9))
    c.single(fmt, K, E, "dim0_-1", patched(base, 16, "<q", -1))
    c.single(fmt, K, E, "dim4_2^40", patched(base, 16, "<qqqqq", (4, 4, 5, 6, 2 ** 40)))
    for v in (0, 540, 543, -544, 2 ** 62, 2 ** 63 - 1):
        c.single(fmt, K, E, f"vox_offset_{v}", patched(base, 168, "<q", v))
    for i, v in [(1, NAN), (2, INF), (3, 0.0), (1, -3.0), (0, NAN)]:
        c.single(fmt, K, E, f"pixdim{i}_{v}", patched(base, 104 + 8 * i, "<d", v))
    c.single(fmt, K, E, "srow_x3_NaN", patched(patched(base, 344, "<i", 0), 424, "<d", NAN))
    c.single(fmt, K, E, "quatern_b_Inf", patched(patched(base, 348, "<i", 0), 352, "<d", INF))
    c.single(fmt, K, E, "slope2_interInf", patched(base, 176, "<dd", (2.0, INF)))
    for dt in (0, 1, 255, 4096):
        c.single(fmt, K, E, f"datatype_{dt}", patched(base, 12, "<h", dt))
    c.single(fmt, K, E, "magic_text_mode_damage", patched(base, 4, "8s", b"n+2\0\n\x1a\n\0"))
    c.single(fmt, K, E, "magic_n+1_in_nifti2", patched(base, 4, "8s", b"n+1\0\r\n\x1a\n"))
    c.single(fmt, K, E, "sizeof_540_nifti1_body", patched(nifti_bytes(1), 0, "<i", 540))
    c.flips(fmt, K, E, base, 10, region=(0, 544))


# ----------------------------------------------------------------------------------------------
# MGH / MGZ

def mgh_bytes(arr=None, footer=True):
    import nibabel as nib
    arr = base_array(np.float32) if arr is None else arr
    img = nib.MGHImage(arr, base_affine())
    b = img.to_bytes()
    if not footer:
        b = b[:284 + arr.nbytes]
    return b


MGH_FIELDS = [0, 4, 8, 12, 16, 20, 24, 28, 30, 34, 38, 42, 54, 66, 78, 90, 284]


def gen_mgh(c, fmt="mgh", E=".mgh", wrap=None):
    K = "image"
    w = wrap or (lambda d: d)
    base = mgh_bytes()
    data_end = 284 + 480
    c.single(fmt, K, E, "valid", w(base), "ok")
    c.single(fmt, K, E, "valid_no_footer", w(base[:data_end]), "ok")
    c.single(fmt, K, E, "valid_int16", w(mgh_bytes(base_array(np.int16))), "ok")
    c.single(fmt, K, E, "valid_uint8", w(mgh_bytes(base_array(np.uint8))), "ok")
    c.single(fmt, K, E, "goodras_0", w(patched(base, 28, ">h", 0)), "ok")
    c.truncations(fmt, K, E, base, MGH_FIELDS + [500, data_end], n_random=2, wrap=wrap, either_from=data_end)
    c.single(fmt, K, E, "version_2", w(patched(base, 0, ">i", 2)))
    c.single(fmt, K, E, "version_0", w(patched(base, 0, ">i", 0)))
    for i, v in [(0, 0), (0, -1), (1, -5), (2, 0), (3, 0), (3, -1), (0, 2 ** 31 - 1), (3, 2 ** 31 - 1)]:
        c.single(fmt, K, E, f"dim{i}_{v}", w(patched(base, 4 + 4 * i, ">i", v)))
    c.single(fmt, K, E, "dims_100000_cubed", w(patched(base, 4, ">iii", (100000, 100000, 100000))))
    for t in (2, 5, 6, 7, 9, 10, 99, -1):
        c.single(fmt, K, E, f"type_{t}", w(patched(base, 20, ">i", t)))
    for i, v in [(0, NAN), (0, 0.0), (1, -1.0), (2, INF)]:
        c.single(fmt, K, E, f"delta{i}_{v}", w(patched(base, 30 + 4 * i, ">f", v)))
    c.single(fmt, K, E, "mdc_NaN", w(patched(base, 42, ">f", NAN)))
    c.single(fmt, K, E, "mdc_singular", w(patched(base, 42, ">9f", (0.0,) * 9)))
    c.single(fmt, K, E, "mdc_not_orthonormal", w(patched(base, 42, ">9f", (1, 2, 3, 2, 3, 1, 3, 1, 2))),
             "either")
    c.single(fmt, K, E, "cras_Inf", w(patched(base, 78, ">f", INF)))
    c.single(fmt, K, E, "goodras_0_NaN_unused", w(patched(patched(base, 28, ">h", 0), 30, ">f", NAN)),
             "ok")
    # footer tags
    tail = base[:data_end] + struct.pack(">5f", 2.0, 0.0, 0.0, 0.0, 3.0)
    c.single(fmt, K, E, "tag_len_past_end", w(tail + struct.pack(">iq", 41, 10 ** 6) + b"UNKNOWN"), "ok")
    c.single(fmt, K, E, "tag_len_huge", w(tail + struct.pack(">iq", 3, 2 ** 62) + b"x"), "ok")
    c.single(fmt, K, E, "tag_len_negative", w(tail + struct.pack(">iq", 3, -5) + b"x"), "ok")
    c.single(fmt, K, E, "tag_unknown_id", w(tail + struct.pack(">iq", 9999, 4) + b"abcd"), "ok")
    c.single(fmt, K, E, "tag_30_short", w(tail + struct.pack(">ii", 30, 1 << 30)), "ok")
    c.single(fmt, K, E, "footer_partial", w(base[:data_end] + b"\x40\x00"), "ok")
    c.flips(fmt, K, E, base, 8, region=(0, 284), wrap=wrap)


def gen_mgz(c):
    fmt, K, E = "mgz", "image", ".mgz"
    raw = mgh_bytes()
    c.single(fmt, K, E, "valid", gz(raw), "ok")
    c.single(fmt, K, E, "valid_no_footer", gz(raw[:284 + 480]), "ok")
    c.single(fmt, K, E, "goodras_0", gz(patched(raw, 28, ">h", 0)), "ok")
    for cut in (0, 28, 200, 284, 500, 284 + 480 - 1):
        c.single(fmt, K, E, f"inner_trunc_{cut}", gz(raw[:cut]))
    c.single(fmt, K, E, "dims_100000_cubed", gz(patched(raw, 4, ">iii", (100000, 100000, 100000))))
    c.single(fmt, K, E, "dim0_-1", gz(patched(raw, 4, ">i", -1)))
    c.single(fmt, K, E, "type_6", gz(patched(raw, 20, ">i", 6)))
    c.single(fmt, K, E, "delta0_NaN", gz(patched(raw, 30, ">f", NAN)))
    c.single(fmt, K, E, "tag_len_huge", gz(raw + struct.pack(">iq", 3, 2 ** 62) + b"x"), "ok")
    c.flips(fmt, K, E, raw, 6, region=(0, 284), wrap=gz)
    base = gz(raw)
    for cut in (5, 20, len(base) // 2):
        c.single(fmt, K, E, f"gz_cut_{cut}", base[:cut])
    c.single(fmt, K, E, f"gz_trailer_cut_{len(base) - 4}", base[:len(base) - 4], "either")
    c.single(fmt, K, E, "inflates_huge_footer", gz(raw + bytes(2 * 1024 * 1024)), "either")


# ----------------------------------------------------------------------------------------------
# INRIMAGE

def inr_bytes(keys=None, data=None, header_size=256, magic=b"#INRIMAGE-4#{\n", end=b"##}\n"):
    keys = keys if keys is not None else [
        ("XDIM", "4"), ("YDIM", "5"), ("ZDIM", "6"), ("VDIM", "1"), ("TYPE", "signed fixed"),
        ("PIXSIZE", "16 bits"), ("SCALE", "2**0"), ("CPU", "decm"), ("VX", "2"), ("VY", "3"),
        ("VZ", "4"), ("TX", "10")]
    text = magic + b"".join(f"{k}={v}\n".encode() for k, v in keys)
    if header_size:
        pad = header_size - len(text) - len(end)
        text += b"\n" * max(pad, 0)
    text += end
    data = base_array(np.int16).tobytes(order="F") if data is None else data
    return text + data


def inr_keys(**change):
    keys = [("XDIM", "4"), ("YDIM", "5"), ("ZDIM", "6"), ("VDIM", "1"), ("TYPE", "signed fixed"),
            ("PIXSIZE", "16 bits"), ("SCALE", "2**0"), ("CPU", "decm"), ("VX", "2"), ("VY", "3"),
            ("VZ", "4"), ("TX", "10")]
    out = []
    for k, v in keys:
        if k in change:
            if change[k] is not None:
                out.append((k, change[k]))
        else:
            out.append((k, v))
    return out


def gen_inr(c):
    fmt, K, E = "inr", "image", ".inr"
    base = inr_bytes()
    assert len(base) == 256 + 240
    c.single(fmt, K, E, "valid", base, "ok")
    c.single(fmt, K, E, "valid_512_header", inr_bytes(header_size=512), "ok")
    c.single(fmt, K, E, "unpadded_header", inr_bytes(header_size=0), "either")
    be = base_array(np.int16).astype(">i2").tobytes(order="F")
    c.single(fmt, K, E, "valid_cpu_sgi", inr_bytes(inr_keys(CPU="sgi"), be), "ok")
    c.single(fmt, K, E, "valid_uint8", inr_bytes(inr_keys(TYPE="unsigned fixed", PIXSIZE="8 bits"),
                                                 base_array(np.uint8).tobytes(order="F")), "ok")
    c.single(fmt, K, E, "valid_float", inr_bytes(inr_keys(TYPE="float", PIXSIZE="32 bits"),
                                                 base_array(np.float32).tobytes(order="F")), "ok")
    c.truncations(fmt, K, E, base, [5, 14, 21, 40, 100, 200, 252, 256, 300], n_random=2)
    for key, vals in [("XDIM", ["-1", "0", "abc", "2147483648", "99999999999999999999", "4.5", ""]),
                      ("ZDIM", ["-6"]), ("VDIM", ["0", "-1", "100000"]),
                      ("PIXSIZE", ["12 bits", "16", "0 bits", "128 bits"]),
                      ("TYPE", ["bogus", "complex"]), ("CPU", [None, "xyz", ""]),
                      ("VX", ["0", "-2", "nan", "inf", "1e400", "x"]), ("VZ", [None]),
                      ("TX", ["nan", "inf"])]:
        for v in vals:
            c.single(fmt, K, E, f"{key}_{v}", inr_bytes(inr_keys(**{key: v})),
                     "either" if (key == "VZ" and v is None) else "error")
    c.single(fmt, K, E, "float_8_bits", inr_bytes(inr_keys(TYPE="float", PIXSIZE="8 bits")))
    c.single(fmt, K, E, "dims_100000_cubed",
             inr_bytes(inr_keys(XDIM="100000", YDIM="100000", ZDIM="100000")))
    c.single(fmt, K, E, "dims_2^31_each", inr_bytes(inr_keys(XDIM="2147483647", YDIM="2147483647")))
    c.single(fmt, K, E, "no_end_marker", inr_bytes(end=b""))
    c.single(fmt, K, E, "bad_magic", inr_bytes(magic=b"#INRIMAGE-5#{\n"))
    c.single(fmt, K, E, "no_magic", inr_bytes(magic=b""))
    c.single(fmt, K, E, "long_line", inr_bytes(inr_keys(TX="1" + "0" * 300), header_size=512))
    c.single(fmt, K, E, "data_short", base[:-2])
    c.single(fmt, K, E, "data_long", base + bytes(10), "either")
    c.single(fmt, K, E, "duplicate_xdim", inr_bytes(inr_keys() + [("XDIM", "9")]), "either")
    c.flips(fmt, K, E, base, 10, region=(0, 256))


def gen_inr_gz(c):
    fmt, K, E = "inrgz", "image", ".inr.gz"
    base = inr_bytes()
    zb = gz(base)
    c.single(fmt, K, E, "valid", zb, "ok")
    for cut in (3, 30, len(zb) // 2, len(zb) - 1):
        c.single(fmt, K, E, f"gz_cut_{cut}", zb[:cut])
    c.single(fmt, K, E, "inner_data_short", gz(base[:-2]))
    c.single(fmt, K, E, "dims_100000_cubed", gz(inr_bytes(inr_keys(XDIM="100000", YDIM="100000",
                                                                   ZDIM="100000"))))
    c.flips(fmt, K, E, zb, 4)


# ----------------------------------------------------------------------------------------------
# NRRD

NRRD_FIELDS = [
    ("type", "short"), ("dimension", "3"), ("space", "left-posterior-superior"), ("sizes", "4 5 6"),
    ("space directions", "(2,0,0) (0,3,0) (0,0,4)"), ("kinds", "domain domain domain"),
    ("endian", "little"), ("encoding", "raw"), ("space origin", "(1,2,3)")]


def nrrd_header(magic="NRRD0004", **change):
    lines = [magic]
    keys = [k for k, _ in NRRD_FIELDS]
    for k, v in NRRD_FIELDS:
        kk = k.replace(" ", "_")
        if kk in change:
            if change[kk] is not None:
                lines.append(f"{k}: {change[kk]}")
        else:
            lines.append(f"{k}: {v}")
    for kk, v in change.items():
        k = kk.replace("_", " ")
        if k not in keys and v is not None:
            lines.append(f"{k}: {v}")
    return ("\n".join(lines) + "\n").encode()


def nrrd_raw():
    return base_array(np.int16).tobytes(order="F")


def gen_nrrd(c):
    fmt, K, E = "nrrd", "image", ".nrrd"
    raw = nrrd_raw()
    base = nrrd_header() + b"\n" + raw
    c.single(fmt, K, E, "valid", base, "ok")
    c.single(fmt, K, E, "valid_gzip", nrrd_header(encoding="gzip") + b"\n" + gz(raw), "ok")
    ascii_ = " ".join(str(v) for v in range(120)).encode()
    c.single(fmt, K, E, "valid_ascii", nrrd_header(encoding="ascii") + b"\n" + ascii_, "ok")
    c.single(fmt, K, E, "valid_hex", nrrd_header(encoding="hex") + b"\n" + raw.hex().encode(), "ok")
    c.single(fmt, K, E, "valid_spacings", nrrd_header(space=None, space_directions=None,
                                                       space_origin=None, spacings="2 3 4") + b"\n" + raw,
             "ok")
    u8 = base_array(np.uint8).tobytes(order="F")
    c.single(fmt, K, E, "valid_uchar_no_endian", nrrd_header(type="uchar", endian=None) + b"\n" + u8, "ok")
    hdr_len = len(nrrd_header()) + 1
    line_ends = [m.end() for m in re.finditer(b"\n", base[:hdr_len])]
    c.truncations(fmt, K, E, base, line_ends + [hdr_len + 100], n_random=2)
    bad = {
        "dimension_0": dict(dimension="0"), "dimension_-1": dict(dimension="-1"),
        "dimension_17": dict(dimension="17", sizes=" ".join(["1"] * 17)),
        "dimension_16_17sizes": dict(dimension="16", sizes=" ".join(["1"] * 17)),
        "sizes_too_few": dict(sizes="4 5"), "sizes_too_many": dict(sizes="4 5 6 7"),
        "sizes_0": dict(sizes="4 0 6"), "sizes_-1": dict(sizes="4 -1 6"),
        "sizes_100000_cubed": dict(sizes="100000 100000 100000"),
        "sizes_overflow": dict(sizes="4294967296 4294967296 4294967296"),
        "sizes_text": dict(sizes="4 five 6"),
        "type_bogus": dict(type="quaternion"), "encoding_bzip2": dict(encoding="bzip2"),
        "encoding_bogus": dict(encoding="rot13"), "no_endian_short": dict(endian=None),
        "endian_bogus": dict(endian="middle"),
        "space_directions_none_all": dict(space_directions="none none none"),
        "space_directions_NaN": dict(space_directions="(nan,0,0) (0,3,0) (0,0,4)"),
        "space_directions_Inf": dict(space_directions="(inf,0,0) (0,3,0) (0,0,4)"),
        "space_directions_zero": dict(space_directions="(0,0,0) (0,3,0) (0,0,4)"),
        "space_directions_singular": dict(space_directions="(2,0,0) (4,0,0) (0,0,4)"),
        "space_directions_too_few": dict(space_directions="(2,0,0) (0,3,0)"),
        "space_directions_2comp": dict(space_directions="(2,0) (0,3) (0,0)"),
        "space_origin_NaN": dict(space_origin="(nan,2,3)"),
        "space_origin_Inf": dict(space_origin="(1,inf,3)"),
        "space_origin_garbage": dict(space_origin="(1,2"),
        "space_bogus": dict(space="inside-out"),
        "spacings_NaN": dict(space=None, space_directions=None, space_origin=None, spacings="nan 3 4"),
        "spacings_0": dict(space=None, space_directions=None, space_origin=None, spacings="2 0 4"),
        "spacings_-2": dict(space=None, space_directions=None, space_origin=None, spacings="-2 3 4"),
        "byte_skip_huge": dict(byte_skip="1000000"), "byte_skip_-5": dict(byte_skip="-5"),
        "byte_skip_-1_gzip": dict(byte_skip="-1", encoding="gzip"),
        "line_skip_huge": dict(line_skip="100000"),
        "no_type": dict(type=None), "no_dimension": dict(dimension=None), "no_sizes": dict(sizes=None),
        "no_encoding": dict(encoding=None),
    }
    for name, ch in bad.items():
        data = raw
        if ch.get("encoding") == "gzip":
            data = gz(raw)
        c.single(fmt, K, E, name, nrrd_header(**ch) + b"\n" + data)
    c.single(fmt, K, E, "byte_skip_-1_raw", nrrd_header(byte_skip="-1") + b"\n" + raw, "ok")
    c.single(fmt, K, E, "magic_NRRD0009", nrrd_header(magic="NRRD0009") + b"\n" + raw, "either")
    c.single(fmt, K, E, "magic_bad", nrrd_header(magic="NRRX0004") + b"\n" + raw)
    c.single(fmt, K, E, "no_blank_line", nrrd_header() + raw)
    c.single(fmt, K, E, "raw_short", base[:-1])
    c.single(fmt, K, E, "raw_long", base + b"xx", "either")
    c.single(fmt, K, E, "gzip_cut", nrrd_header(encoding="gzip") + b"\n" + gz(raw)[:40])
    c.single(fmt, K, E, "gzip_short_content", nrrd_header(encoding="gzip") + b"\n" + gz(raw[:200]))
    c.single(fmt, K, E, "gzip_garbage", nrrd_header(encoding="gzip") + b"\n" + b"\x1f\x8b" + bytes(50))
    c.single(fmt, K, E, "ascii_too_few", nrrd_header(encoding="ascii") + b"\n" + ascii_[:100])
    c.single(fmt, K, E, "ascii_not_numbers", nrrd_header(encoding="ascii") + b"\n" + b"a b c " * 40)
    c.single(fmt, K, E, "ascii_NaN_in_short", nrrd_header(encoding="ascii") + b"\n" + b"nan " * 120)
    c.single(fmt, K, E, "hex_odd", nrrd_header(encoding="hex") + b"\n" + raw.hex().encode()[:-1])
    c.single(fmt, K, E, "hex_bad_digit", nrrd_header(encoding="hex") + b"\n" + b"zz" * 240)
    c.single(fmt, K, E, "field_no_colon", nrrd_header() + b"thisisnotafield\n\n" + raw)
    c.single(fmt, K, E, "duplicate_sizes", nrrd_header(sizes="4 5 6") + b"sizes: 9 9 9\n\n" + raw, "either")
    c.single(fmt, K, E, "kinds_too_few", nrrd_header(kinds="domain") + b"\n" + raw)
    c.single(fmt, K, E, "key_value_huge_line", nrrd_header() + b"x:=" + b"a" * 30000 + b"\n\n" + raw,
             "either")
    c.single(fmt, K, E, "data_file_in_attached",
             nrrd_header(data_file="/etc/hostname") + b"\n", "error")
    c.flips(fmt, K, E, base, 10, region=(0, hdr_len))


def gen_nhdr(c):
    fmt, K, E = "nhdr", "image", ".nhdr"
    raw = nrrd_raw()
    slices = [raw[i * 40:(i + 1) * 40] for i in range(6)]

    def det(name, files, expect="error", **ch):
        files = dict(files)
        files["img.nhdr"] = nrrd_header(**ch)
        c.add(fmt, K, name, files, "img.nhdr", expect)

    det("valid", {"img.raw": raw}, "ok", data_file="img.raw")
    det("valid_gzip", {"img.raw.gz": gz(raw)}, "ok", data_file="img.raw.gz", encoding="gzip")
    det("valid_pattern", {f"sl{i:03d}.raw": s for i, s in enumerate(slices)}, "ok",
        data_file="sl%03d.raw 0 5 1 2")
    det("valid_list", {f"s{i}.raw": s for i, s in enumerate(slices)}, "ok",
        data_file="LIST 2\n" + "\n".join(f"s{i}.raw" for i in range(6)))
    det("valid_subfolder", {"sub/img.raw": raw}, "ok", data_file="sub/img.raw")
    det("missing_data_file", {}, data_file="img.raw")
    det("data_file_short", {"img.raw": raw[:-3]}, data_file="img.raw")
    det("data_file_is_folder", {"img.raw/x": b"x"}, data_file="img.raw")
    det("list_2_of_6", {f"s{i}.raw": s for i, s in enumerate(slices)},
        data_file="LIST 2\ns0.raw\ns1.raw")
    det("list_-1", {f"s{i}.raw": s for i, s in enumerate(slices)},
        data_file="LIST -1\n" + "\n".join(f"s{i}.raw" for i in range(6)))
    det("list_slice_short", {"s0.raw": slices[0][:-1], **{f"s{i}.raw": s for i, s in enumerate(slices) if i}},
        data_file="LIST 2\n" + "\n".join(f"s{i}.raw" for i in range(6)))
    det("pattern_missing_one", {f"sl{i:03d}.raw": s for i, s in enumerate(slices) if i != 3},
        data_file="sl%03d.raw 0 5 1 2")
    det("pattern_step_0", {f"sl{i:03d}.raw": s for i, s in enumerate(slices)},
        data_file="sl%03d.raw 0 5 0 2")
    det("pattern_huge_range", {f"sl{i:03d}.raw": s for i, s in enumerate(slices)},
        data_file="sl%03d.raw 0 2000000000 1 2")
    det("pattern_format_s", {f"sl{i:03d}.raw": s for i, s in enumerate(slices)},
        data_file="sl%s%s%n.raw 0 5 1 2")
    out = c.outside("nhdr_outside.raw", raw)
    det("data_file_absolute", {}, data_file=out)
    det("data_file_dotdot", {}, data_file="../../outside/nhdr_outside.raw")
    det("data_file_etc_hostname", {}, data_file="/etc/hostname")
    det("data_file_dev_zero", {}, data_file="/dev/zero")
    det("data_file_dev_urandom_gzip", {}, data_file="/dev/urandom", encoding="gzip")
    det("list_dotdot", {f"s{i}.raw": s for i, s in enumerate(slices)},
        data_file="LIST 2\n" + "\n".join((f"s{i}.raw" if i else "../../outside/nhdr_outside.raw")
                                          for i in range(6)))
    det("data_file_empty_name", {"img.raw": raw}, data_file="")
    det("byte_skip_past", {"img.raw": raw}, data_file="img.raw", byte_skip="300")
    det("byte_skip_-1_ok", {"img.raw": b"HEAD" + raw}, "ok", data_file="img.raw", byte_skip="-1")
    det("line_skip_past", {"img.raw": raw}, data_file="img.raw", line_skip="50")
    det("sizes_100000_cubed", {"img.raw": raw}, data_file="img.raw", sizes="100000 100000 100000")
    det("gzip_cut", {"img.raw.gz": gz(raw)[:30]}, data_file="img.raw.gz", encoding="gzip")


# ----------------------------------------------------------------------------------------------
# MetaImage

MHA_KEYS = [("ObjectType", "Image"), ("NDims", "3"), ("BinaryData", "True"),
            ("BinaryDataByteOrderMSB", "False"), ("CompressedData", "False"),
            ("TransformMatrix", "1 0 0 0 1 0 0 0 1"), ("Offset", "1 2 3"),
            ("ElementSpacing", "2 3 4"), ("DimSize", "4 5 6"), ("ElementType", "MET_SHORT"),
            ("ElementDataFile", "LOCAL")]


def mha_header(extra_before_data=None, **change):
    lines = []
    for k, v in MHA_KEYS:
        if k == "ElementDataFile" and extra_before_data:
            for kk, vv in extra_before_data:
                lines.append(f"{kk} = {vv}")
        if k == "ElementDataFile":  # keys outside MHA_KEYS (e.g. ElementNumberOfChannels)
            known = {kk for kk, _ in MHA_KEYS}
            lines += [f"{kk} = {vv}" for kk, vv in change.items() if kk not in known and vv is not None]
        if k in change:
            if change[k] is not None:
                lines.append(f"{k} = {change[k]}")
        else:
            lines.append(f"{k} = {v}")
    return ("\n".join(lines) + "\n").encode()


def gen_mha(c):
    fmt, K, E = "mha", "image", ".mha"
    raw = nrrd_raw()
    base = mha_header() + raw
    c.single(fmt, K, E, "valid", base, "ok")
    z = zlib.compress(raw)
    c.single(fmt, K, E, "valid_compressed",
             mha_header([("CompressedDataSize", str(len(z)))], CompressedData="True") + z, "ok")
    c.single(fmt, K, E, "valid_msb", mha_header(BinaryDataByteOrderMSB="True") +
             base_array(np.int16).astype(">i2").tobytes(order="F"), "ok")
    c.single(fmt, K, E, "valid_uchar", mha_header(ElementType="MET_UCHAR") +
             base_array(np.uint8).tobytes(order="F"), "ok")
    c.single(fmt, K, E, "valid_no_matrix", mha_header(TransformMatrix=None) + raw, "ok")
    line_ends = [m.end() for m in re.finditer(b"\n", mha_header())]
    c.truncations(fmt, K, E, base, line_ends + [len(mha_header()) + 7], n_random=2)
    bad = {
        "NDims_0": dict(NDims="0"), "NDims_-1": dict(NDims="-1"), "NDims_11": dict(NDims="11"),
        "NDims_5": dict(NDims="5", DimSize="4 5 6 1 1"), "NDims_text": dict(NDims="three"),
        "DimSize_100000_cubed": dict(DimSize="100000 100000 100000"),
        "DimSize_neg": dict(DimSize="4 -5 6"), "DimSize_0": dict(DimSize="4 0 6"),
        "DimSize_too_few": dict(DimSize="4 5"), "DimSize_overflow": dict(DimSize="4294967297 4294967297 8"),
        "DimSize_float": dict(DimSize="4.5 5 6"),
        "ElementType_bogus": dict(ElementType="MET_QUATERNION"), "ElementType_missing": dict(ElementType=None),
        "channels_0": dict(ElementNumberOfChannels="0"), "channels_65": dict(ElementNumberOfChannels="65"),
        "channels_-1": dict(ElementNumberOfChannels="-1"),
        "spacing_NaN": dict(ElementSpacing="nan 3 4"), "spacing_0": dict(ElementSpacing="2 0 4"),
        "spacing_neg": dict(ElementSpacing="2 3 -4"), "spacing_Inf": dict(ElementSpacing="inf 3 4"),
        "spacing_too_few": dict(ElementSpacing="2 3"),
        "offset_NaN": dict(Offset="nan 2 3"), "offset_Inf": dict(Offset="1 -inf 3"),
        "matrix_singular": dict(TransformMatrix="1 0 0 1 0 0 0 0 1"),
        "matrix_NaN": dict(TransformMatrix="nan 0 0 0 1 0 0 0 1"),
        "matrix_not_orthonormal": dict(TransformMatrix="1 0.5 0 0 1 0 0 0 1"),
        "matrix_too_few": dict(TransformMatrix="1 0 0 0 1"),
        "ElementDataFile_missing": dict(ElementDataFile=None),
        "NDims_missing": dict(NDims=None), "DimSize_missing": dict(DimSize=None),
        "compressed_no_size": dict(CompressedData="True"),
    }
    for name, ch in bad.items():
        data = zlib.compress(raw) if ch.get("CompressedData") == "True" else raw
        c.single(fmt, K, E, name, mha_header(**ch) + data)
    c.single(fmt, K, E, "local_short", base[:len(mha_header()) + 10])
    c.single(fmt, K, E, "local_long", base + b"zz", "either")
    c.single(fmt, K, E, "key_after_datafile", mha_header() + b"NDims = 3\n" + raw)
    z = zlib.compress(raw)
    comp = lambda size, data: mha_header([("CompressedDataSize", str(size))], CompressedData="True") + data
    c.single(fmt, K, E, "compressed_cut_8", comp(8, z[:8]))
    c.single(fmt, K, E, "compressed_size_too_large", comp(len(z) + 1000, z))
    c.single(fmt, K, E, "compressed_size_too_small", comp(len(z) - 5, z))
    c.single(fmt, K, E, "compressed_size_neg", comp(-1, z))
    c.single(fmt, K, E, "compressed_inflates_short", comp(len(zlib.compress(raw[:100])), zlib.compress(raw[:100])))
    big = zlib.compress(raw + bytes(2 * 1024 * 1024))
    c.single(fmt, K, E, "compressed_inflates_long", comp(len(big), big))
    c.single(fmt, K, E, "compressed_garbage", comp(60, bytes(range(60))))
    c.single(fmt, K, E, "datafile_etc_hostname", mha_header(ElementDataFile="/etc/hostname"))
    c.single(fmt, K, E, "list_-1_local", mha_header(ElementDataFile="LIST -1") + raw)
    c.single(fmt, K, E, "header_only", mha_header())
    c.single(fmt, K, E, "binary_false", mha_header(BinaryData="False") + b" ".join(b"%d" % i for i in range(120)),
             "either")
    c.single(fmt, K, E, "line_huge", b"Comment = " + b"x" * 40000 + b"\n" + base, "either")
    c.single(fmt, K, E, "no_equals", b"NDims 3\n" + base)
    c.flips(fmt, K, E, base, 10, region=(0, len(mha_header())))


def gen_mhd(c):
    fmt, K = "mhd", "image"
    raw = nrrd_raw()
    slices = [raw[i * 40:(i + 1) * 40] for i in range(6)]

    def det(name, files, expect="error", **ch):
        files = dict(files)
        files["img.mhd"] = mha_header(**ch)
        c.add(fmt, K, name, files, "img.mhd", expect)

    det("valid", {"img.raw": raw}, "ok", ElementDataFile="img.raw")
    z = zlib.compress(raw)
    c.add(fmt, K, "valid_compressed", {"img.zraw": z, "img.mhd": mha_header(
        [("CompressedDataSize", str(len(z)))], CompressedData="True", ElementDataFile="img.zraw")},
        "img.mhd", "ok")
    det("valid_pattern", {f"sl{i:03d}.raw": s for i, s in enumerate(slices)}, "ok",
        ElementDataFile="sl%03d.raw 0 5 1")
    det("valid_list_2d", {f"s{i}.raw": s for i, s in enumerate(slices)}, "ok",
        ElementDataFile="LIST 2D\n" + "\n".join(f"s{i}.raw" for i in range(6)))
    det("list_2_of_6", {f"s{i}.raw": s for i, s in enumerate(slices)},
        ElementDataFile="LIST 2D\ns0.raw\ns1.raw")
    det("list_-1", {f"s{i}.raw": s for i, s in enumerate(slices)},
        ElementDataFile="LIST -1\n" + "\n".join(f"s{i}.raw" for i in range(6)))
    det("list_slice_short", {"s0.raw": slices[0][:20], **{f"s{i}.raw": s for i, s in enumerate(slices) if i}},
        ElementDataFile="LIST 2D\n" + "\n".join(f"s{i}.raw" for i in range(6)))
    det("pattern_missing_one", {f"sl{i:03d}.raw": s for i, s in enumerate(slices) if i != 2},
        ElementDataFile="sl%03d.raw 0 5 1")
    det("pattern_step_0", {f"sl{i:03d}.raw": s for i, s in enumerate(slices)},
        ElementDataFile="sl%03d.raw 0 5 0")
    det("pattern_step_-1", {f"sl{i:03d}.raw": s for i, s in enumerate(slices)},
        ElementDataFile="sl%03d.raw 0 5 -1")
    det("pattern_huge", {f"sl{i:03d}.raw": s for i, s in enumerate(slices)},
        ElementDataFile="sl%03d.raw 0 2000000000 1")
    det("pattern_format_n", {f"sl{i:03d}.raw": s for i, s in enumerate(slices)},
        ElementDataFile="sl%n%s.raw 0 5 1")
    out = c.outside("mhd_outside.raw", raw)
    det("datafile_absolute", {}, ElementDataFile=out)
    det("datafile_dotdot", {}, ElementDataFile="../../outside/mhd_outside.raw")
    det("datafile_etc_hostname", {}, ElementDataFile="/etc/hostname")
    det("datafile_dev_zero", {}, ElementDataFile="/dev/zero")
    det("datafile_missing", {}, ElementDataFile="img.raw")
    det("datafile_short", {"img.raw": raw[:100]}, ElementDataFile="img.raw")
    det("datafile_long", {"img.raw": raw + bytes(10)}, "either", ElementDataFile="img.raw")
    det("list_dotdot", {f"s{i}.raw": s for i, s in enumerate(slices)},
        ElementDataFile="LIST 2D\n" + "\n".join(("../../outside/mhd_outside.raw" if i == 0 else f"s{i}.raw")
                                                 for i in range(6)))
    det("datafile_folder", {"img.raw/x": b"x"}, ElementDataFile="img.raw")
    det("DimSize_100000_cubed", {"img.raw": raw}, ElementDataFile="img.raw", DimSize="100000 100000 100000")
    c.add(fmt, K, "compressed_cut", {"img.zraw": z[:10], "img.mhd": mha_header(
        [("CompressedDataSize", "10")], CompressedData="True", ElementDataFile="img.zraw")}, "img.mhd")


# ----------------------------------------------------------------------------------------------
# PNG

def png_chunk(kind, data, crc=None):
    crc = zlib.crc32(kind + data) & 0xFFFFFFFF if crc is None else crc
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


PNG_SIG = b"\x89PNG\r\n\x1a\n"


def png_bytes(w=6, h=5, depth=8, ctype=0, raw=None, ihdr=None, idat=None, extra=b"", iend=True):
    ch = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(ctype, 1)
    bpp = max(1, depth * ch // 8)
    row = w * depth * ch // 8
    if raw is None:
        vals = bytes((i * 7) % 256 for i in range(row * h))
        raw = b"".join(b"\x00" + vals[r * row:(r + 1) * row] for r in range(h))
    del bpp
    ihdr = struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, 0) if ihdr is None else ihdr
    idat = zlib.compress(raw) if idat is None else idat
    out = PNG_SIG + png_chunk(b"IHDR", ihdr) + extra + png_chunk(b"IDAT", idat)
    if iend:
        out += png_chunk(b"IEND", b"")
    return out


def gen_png(c):
    fmt, K, E = "png", "image", ".png"
    base = png_bytes()
    c.single(fmt, K, E, "valid", base, "ok")
    c.single(fmt, K, E, "valid_16bit", png_bytes(depth=16), "ok")
    c.single(fmt, K, E, "valid_rgb", png_bytes(ctype=2), "either")
    c.single(fmt, K, E, "valid_palette", png_bytes(ctype=3, extra=png_chunk(b"PLTE", bytes(range(256)) * 3)),
             "either")
    bounds = [8, 12, 16, 29, 33, 37, 41, len(base) - 12, len(base) - 4]
    c.truncations(fmt, K, E, base, bounds, n_random=3)
    ih = lambda w=6, h=5, d=8, t=0, comp=0, filt=0, inter=0: struct.pack(">IIBBBBB", w, h, d, t, comp, filt,
                                                                         inter)
    for name, hdr in [("width_0", ih(w=0)), ("height_0", ih(h=0)), ("width_2^31-1", ih(w=2 ** 31 - 1)),
                      ("width_2^32-1", ih(w=2 ** 32 - 1)), ("100000x100000", ih(w=100000, h=100000)),
                      ("depth_3", ih(d=3)), ("depth_7", ih(d=7)), ("depth_0", ih(d=0)),
                      ("ctype_1", ih(t=1)), ("ctype_5", ih(t=5)), ("ctype_7", ih(t=7)),
                      ("rgb_depth_4", ih(t=2, d=4)), ("compression_1", ih(comp=1)),
                      ("filter_1", ih(filt=1)), ("interlace_2", ih(inter=2))]:
        c.single(fmt, K, E, name, png_bytes(ihdr=hdr))
    c.single(fmt, K, E, "ihdr_short", png_bytes(ihdr=ih()[:9]))
    c.single(fmt, K, E, "ihdr_bad_crc", PNG_SIG + png_chunk(b"IHDR", ih(), crc=0) + base[33:])
    idat_at = 33
    c.single(fmt, K, E, "idat_bad_crc", base[:idat_at] + png_chunk(b"IDAT", zlib.compress(b"\0" * 35), crc=1) +
             png_chunk(b"IEND", b""), "either")
    c.single(fmt, K, E, "idat_garbage", png_bytes(idat=bytes(range(40))))
    c.single(fmt, K, E, "idat_short_image", png_bytes(raw=b"\x00" * 12))
    c.single(fmt, K, E, "idat_cut_stream", png_bytes(idat=zlib.compress(bytes(35))[:10]))
    c.single(fmt, K, E, "idat_too_much", png_bytes(raw=bytes(35) + bytes(10000)), "either")
    c.single(fmt, K, E, "row_filter_9", png_bytes(raw=b"".join(b"\x09" + bytes(6) for _ in range(5))))
    c.single(fmt, K, E, "no_idat", PNG_SIG + png_chunk(b"IHDR", ih()) + png_chunk(b"IEND", b""))
    c.single(fmt, K, E, "no_iend", png_bytes(iend=False), "either")
    c.single(fmt, K, E, "idat_before_ihdr", PNG_SIG + png_chunk(b"IDAT", zlib.compress(bytes(35))) +
             png_chunk(b"IHDR", ih()) + png_chunk(b"IEND", b""))
    c.single(fmt, K, E, "palette_missing", png_bytes(ctype=3))
    c.single(fmt, K, E, "chunk_len_huge", base[:33] + struct.pack(">I", 0x7FFFFFFF) + base[37:])
    c.single(fmt, K, E, "chunk_len_past_end", base[:33] + struct.pack(">I", 5000) + base[37:])
    c.single(fmt, K, E, "bad_signature", b"\x89PNX\r\n\x1a\n" + base[8:])
    c.single(fmt, K, E, "only_signature", PNG_SIG)
    c.single(fmt, K, E, "many_chunks", PNG_SIG + png_chunk(b"IHDR", ih()) + png_chunk(b"tEXt", b"k\0v") * 2000 +
             png_chunk(b"IDAT", zlib.compress(bytes(35))) + png_chunk(b"IEND", b""), "ok")
    c.flips(fmt, K, E, base, 10)


# ----------------------------------------------------------------------------------------------
# TIFF

def tiff_bytes(w=6, h=5, bps=8, pages=1, entries_change=None, endian="<", data=None, next_ifd=None,
               strip_offset=None, strip_bytes=None):
    """Uncompressed grey baseline TIFF, one strip per page; pages are chained IFDs."""
    E = endian
    bpp = max(1, bps // 8)
    page_bytes = w * h * bpp
    data = data if data is not None else bytes((i * 5) % 256 for i in range(page_bytes * pages))
    out = bytearray((b"II" if E == "<" else b"MM") + struct.pack(E + "HI", 42, 8))
    ifd_size = 2 + 10 * 12 + 4
    data_start = 8 + ifd_size * pages
    for p in range(pages):
        ents = {256: (4, w), 257: (4, h), 258: (3, bps), 259: (3, 1), 262: (3, 1),
                273: (4, data_start + p * page_bytes if strip_offset is None else strip_offset),
                277: (3, 1), 278: (4, h),
                279: (4, page_bytes if strip_bytes is None else strip_bytes), 284: (3, 1)}
        for k, v in (entries_change or {}).items():
            if v is None:
                ents.pop(k, None)
            else:
                ents[k] = v
        items = sorted(ents.items())
        ifd = bytearray(struct.pack(E + "H", len(items)))
        for tag, (typ, val) in items:
            if typ == 3:
                ifd += struct.pack(E + "HHIH2x", tag, typ, 1, val & 0xFFFF)
            else:
                ifd += struct.pack(E + "HHII", tag, typ, 1, val & 0xFFFFFFFF)
        ifd += bytes(12 * (10 - len(items))) if len(items) < 10 else b""
        nxt = 8 + ifd_size * (p + 1) if p + 1 < pages else 0
        if next_ifd is not None:
            nxt = next_ifd
        ifd += struct.pack(E + "I", nxt)
        out += ifd[:ifd_size] if len(items) <= 10 else ifd
    return bytes(out) + data


def gen_tiff(c):
    fmt, K, E = "tiff", "image", ".tif"
    base = tiff_bytes()
    c.single(fmt, K, E, "valid", base, "ok")
    c.single(fmt, K, E, "valid_big_endian", tiff_bytes(endian=">"), "ok")
    c.single(fmt, K, E, "valid_16bit", tiff_bytes(bps=16), "ok")
    c.single(fmt, K, E, "valid_3_pages", tiff_bytes(pages=3), "ok")
    c.truncations(fmt, K, E, base, [2, 4, 8, 10, 22, 34, 70, 130, 134, 140], n_random=3)
    c.single(fmt, K, E, "ifd_offset_past_end", patched(base, 4, "<I", 100000))
    c.single(fmt, K, E, "ifd_offset_0", patched(base, 4, "<I", 0))
    c.single(fmt, K, E, "ifd_offset_odd_in_data", patched(base, 4, "<I", 135))
    c.single(fmt, K, E, "ifd_entries_huge", patched(base, 8, "<H", 0xFFFF))
    c.single(fmt, K, E, "ifd_entries_0", patched(base, 8, "<H", 0))
    c.single(fmt, K, E, "ifd_loop", tiff_bytes(next_ifd=8), "either")
    c.single(fmt, K, E, "ifd_loop_2", tiff_bytes(pages=2, next_ifd=8), "either")
    c.single(fmt, K, E, "strip_offset_past_end", tiff_bytes(strip_offset=1 << 30))
    # libtiff reads only the bytes the image needs: the pixels are right, the count is not
    c.single(fmt, K, E, "strip_bytes_past_end", tiff_bytes(strip_bytes=1 << 30), "either")
    c.single(fmt, K, E, "strip_bytes_short", tiff_bytes(strip_bytes=10), "either")
    for name, ch in [("width_0", {256: (4, 0)}), ("height_0", {257: (4, 0)}),
                     ("width_huge", {256: (4, 100000), 257: (4, 100000)}),
                     ("width_2^32-1", {256: (4, 2 ** 32 - 1)}),
                     ("bps_3", {258: (3, 3)}), ("bps_64", {258: (3, 64)}), ("bps_0", {258: (3, 0)}),
                     ("spp_0", {277: (3, 0)}), ("spp_100", {277: (3, 100)}),
                     ("compression_99", {259: (3, 99)}), ("compression_lzw_garbage", {259: (3, 5)}),
                     ("compression_jpeg_garbage", {259: (3, 7)}),
                     ("photometric_9", {262: (3, 9)}), ("rows_per_strip_0", {278: (4, 0)}),
                     ("no_strip_offsets", {273: None}), ("no_width", {256: None}),
                     ("tag_type_bogus", {256: (99, 6)})]:
        c.single(fmt, K, E, name, tiff_bytes(entries_change=ch))
    c.single(fmt, K, E, "bad_magic", b"IX" + base[2:])
    c.single(fmt, K, E, "version_43_bigtiff_garbage", patched(base, 2, "<H", 43))
    c.single(fmt, K, E, "planar_2_one_sample", tiff_bytes(entries_change={284: (3, 2)}), "either")
    c.single(fmt, K, E, "pages_100000_claimed", tiff_bytes(pages=3, entries_change={257: (4, 100000)}))
    c.flips(fmt, K, E, base, 10, region=(0, 134))


# ----------------------------------------------------------------------------------------------
# DICOM

def dicom_slice(k, rows=4, cols=5, z=None, mutate=None):
    import pydicom
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian, MRImageStorage
    root = "1.2.826.0.1.3680043.8.498.77"
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = MRImageStorage
    meta.MediaStorageSOPInstanceUID = f"{root}.3.{k + 1}"
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.is_little_endian = True
    ds.is_implicit_VR = False
    ds.SOPClassUID = MRImageStorage
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.StudyInstanceUID = f"{root}.1"
    ds.SeriesInstanceUID = f"{root}.2"
    ds.FrameOfReferenceUID = f"{root}.4"
    ds.Modality = "MR"
    ds.PatientName = "Fuzz^Corpus"
    ds.PatientID = "FUZZ0001"
    ds.SeriesNumber = 1
    ds.InstanceNumber = k + 1
    ds.Rows = rows
    ds.Columns = cols
    ds.PixelSpacing = [2, 3]
    ds.SliceThickness = 4
    ds.ImagePositionPatient = [1, 2, 3 + 4 * k if z is None else z]
    ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated = 16
    ds.BitsStored = 16
    ds.HighBit = 15
    ds.PixelRepresentation = 1
    ds.RescaleIntercept = 0
    ds.RescaleSlope = 1
    arr = (np.arange(rows * cols, dtype=np.int16) + 20 * k).reshape(rows, cols)
    ds.PixelData = arr.tobytes()
    if mutate:
        mutate(ds)
    buf = io.BytesIO()
    pydicom.dcmwrite(buf, ds, write_like_original=False)
    return buf.getvalue()


def gen_dicom(c):
    fmt, K = "dicom", "image"
    n = 4
    good = [dicom_slice(k) for k in range(n)]

    def series(name, slices, expect="error", extra=None):
        files = {f"series/im{k:02d}.dcm": s for k, s in enumerate(slices)}
        files.update(extra or {})
        if not files:
            files = {"series": None}
        c.add(fmt, K, name, files, "series", expect)

    series("valid", good, "ok")
    series("valid_unsorted_instance_numbers", [good[2], good[0], good[3], good[1]], "ok")
    series("valid_single_slice", good[:1], "either")
    last = good[-1]
    for cut in (0, 10, 128):  # no DICM magic left: a foreign file beside the series
        series(f"slice3_trunc_{cut}", good[:-1] + [last[:cut]], "either")
    for cut in (132, 200, len(last) // 2, len(last) - 40, len(last) - 1):
        series(f"slice3_trunc_{cut}", good[:-1] + [last[:cut]])
    series("empty_folder", [])
    series("junk_file_only", [], extra={"series/notes.txt": b"not dicom\n"})
    series("junk_file_beside", good, "either", extra={"series/notes.txt": b"not dicom\n"})

    def mut_all(name, fn, expect="error"):
        series(name, [dicom_slice(k, mutate=fn) for k in range(n)], expect)

    def set_(attr, val):
        return lambda ds: setattr(ds, attr, val)

    mut_all("rows_0", lambda ds: (setattr(ds, "Rows", 0)))
    mut_all("rows_65535", set_("Rows", 65535))
    mut_all("columns_65535_rows_65535", lambda ds: (setattr(ds, "Rows", 65535), setattr(ds, "Columns", 65535)))
    mut_all("bits_allocated_12", set_("BitsAllocated", 12))
    mut_all("bits_allocated_0", set_("BitsAllocated", 0))
    mut_all("bits_allocated_64", set_("BitsAllocated", 64))
    mut_all("samples_per_pixel_0", set_("SamplesPerPixel", 0))
    mut_all("samples_per_pixel_3", set_("SamplesPerPixel", 3))
    mut_all("pixel_spacing_0", set_("PixelSpacing", [0, 3]))
    mut_all("pixel_spacing_neg", set_("PixelSpacing", [-2, 3]))
    mut_all("pixel_spacing_huge", set_("PixelSpacing", ["1e308", "3"]), "either")
    mut_all("orientation_zero", set_("ImageOrientationPatient", [0, 0, 0, 0, 0, 0]))
    mut_all("orientation_parallel", set_("ImageOrientationPatient", [1, 0, 0, 1, 0, 0]))
    mut_all("pixel_data_short", lambda ds: setattr(ds, "PixelData", ds.PixelData[:10]))
    mut_all("pixel_data_missing", lambda ds: delattr(ds, "PixelData"))
    mut_all("no_position", lambda ds: delattr(ds, "ImagePositionPatient"), "either")
    mut_all("transfer_syntax_bogus",
            lambda ds: setattr(ds.file_meta, "TransferSyntaxUID", "1.2.3.4.5.6.7"))
    series("duplicate_positions", [dicom_slice(k, z=3.0) for k in range(n)])
    series("rows_differ", good[:2] + [dicom_slice(2, rows=6)] + good[3:])
    series("gap_in_positions", [dicom_slice(k, z=[3, 7, 11, 31][k]) for k in range(n)], "either")
    # NaN and Inf through placeholders replaced in the written bytes (pydicom checks DS values)
    for name, attr, val, rep in [("pixel_spacing_NaN", "PixelSpacing", ["2.123456", 3], b"nan     "),
                                 ("pixel_spacing_Inf", "PixelSpacing", ["2.123456", 3], b"inf     "),
                                 ("position_NaN", "ImagePositionPatient", ["1.123456", 2, 3], b"nan     "),
                                 ("orientation_NaN", "ImageOrientationPatient", ["1.123456", 0, 0, 0, 1, 0],
                                  b"nan     ")]:
        sl = []
        for k in range(n):
            b = dicom_slice(k, mutate=set_(attr, val))
            assert b.count(b"2.123456" if "2.1" in str(val[0]) else b"1.123456") == 1
            sl.append(b.replace(b"2.123456" if "2.1" in str(val[0]) else b"1.123456", rep))
        series(name, sl)
    rng = c.rng("dicom-flips")
    for i in range(10):
        d = bytearray(good[1])
        for _ in range(rng.randint(1, 6)):
            d[rng.randrange(128, len(d))] = rng.randrange(256)
        series(f"flip_{i}", [good[0], bytes(d)] + good[2:], "either")
    c.add("dicomfile", K, "valid_single_file", {"im.dcm": good[0]}, "im.dcm", "either")
    c.add("dicomfile", K, "trunc_single_file", {"im.dcm": good[0][:300]}, "im.dcm")


# ----------------------------------------------------------------------------------------------
# Meshes

def ply_bytes(fmt="ascii", points=None, faces=None, header_change=None, vcount=None, fcount=None,
              body_extra=b"", list_type="uchar", idx_type="int"):
    points = TETRA_POINTS if points is None else points
    faces = TETRA_FACES if faces is None else faces
    vcount = len(points) if vcount is None else vcount
    fcount = len(faces) if fcount is None else fcount
    lines = ["ply", f"format {fmt} 1.0", "comment SPACE=LPS", f"element vertex {vcount}",
             "property float x", "property float y", "property float z", f"element face {fcount}",
             f"property list {list_type} {idx_type} vertex_indices", "end_header"]
    for a, b in (header_change or {}).items():
        lines = [b if ln == a else ln for ln in lines]
        lines = [ln for ln in lines if ln is not None]
    head = ("\n".join(lines) + "\n").encode()
    if fmt == "ascii":
        body = "".join(f"{x} {y} {z}\n" for x, y, z in points)
        body += "".join(f"{len(f)} " + " ".join(str(i) for i in f) + "\n" for f in faces)
        return head + body.encode() + body_extra
    e = "<" if fmt == "binary_little_endian" else ">"
    body = b"".join(struct.pack(e + "3f", *p) for p in points)
    for f in faces:
        body += struct.pack(e + "B" + "i" * len(f), len(f), *f)
    return head + body + body_extra


def gen_ply(c):
    K = "mesh"
    for fmt, pf in [("ply_ascii", "ascii"), ("ply_binary", "binary_little_endian")]:
        base = ply_bytes(pf)
        c.single(fmt, K, ".ply", "valid", base, "ok")
        head_len = base.index(b"end_header\n") + 11
        c.truncations(fmt, K, ".ply", base, [m.end() for m in re.finditer(b"\n", base[:head_len])] +
                      [head_len + 6, head_len + 30], n_random=3)
        c.single(fmt, K, ".ply", "vcount_huge", ply_bytes(pf, vcount=10 ** 12))
        c.single(fmt, K, ".ply", "vcount_2^31", ply_bytes(pf, vcount=2 ** 31))
        c.single(fmt, K, ".ply", "vcount_-1", ply_bytes(pf, vcount=-1))
        c.single(fmt, K, ".ply", "vcount_beyond", ply_bytes(pf, vcount=100))
        c.single(fmt, K, ".ply", "fcount_huge", ply_bytes(pf, fcount=10 ** 9))
        c.single(fmt, K, ".ply", "fcount_beyond", ply_bytes(pf, fcount=50))
        c.single(fmt, K, ".ply", "index_out_of_range", ply_bytes(pf, faces=TETRA_FACES[:3] + [(1, 2, 99)]))
        c.single(fmt, K, ".ply", "index_negative", ply_bytes(pf, faces=TETRA_FACES[:3] + [(1, 2, -1)]))
        c.single(fmt, K, ".ply", "index_int_max", ply_bytes(pf, faces=TETRA_FACES[:3] + [(1, 2, 2 ** 31 - 1)]))
        c.single(fmt, K, ".ply", "face_200_same_index", ply_bytes(pf, faces=TETRA_FACES[:3] + [tuple([1] * 200)]),
                 "either")
        c.single(fmt, K, ".ply", "face_200_indices_short", ply_bytes(pf, faces=TETRA_FACES[:3], fcount=4) +
                 (b"200 1 2 3\n" if pf == "ascii" else b"\xc8" + struct.pack("<3i", 1, 2, 3)))
        c.single(fmt, K, ".ply", "face_0_indices", ply_bytes(pf, faces=TETRA_FACES[:3] + [()]), "either")
        c.single(fmt, K, ".ply", "point_NaN", ply_bytes(pf, points=[(NAN, 0, 0)] + TETRA_POINTS[1:]))
        c.single(fmt, K, ".ply", "point_Inf", ply_bytes(pf, points=[(INF, 0, 0)] + TETRA_POINTS[1:]))
        c.single(fmt, K, ".ply", "no_faces", ply_bytes(pf, faces=[]), "either")
        c.single(fmt, K, ".ply", "list_type_float", ply_bytes(pf, list_type="float"))
        c.single(fmt, K, ".ply", "idx_type_bogus", ply_bytes(pf, idx_type="int7"))
        c.single(fmt, K, ".ply", "prop_type_bogus", ply_bytes(pf, header_change={"property float x": "property flot x"}))
        c.single(fmt, K, ".ply", "missing_end_header", ply_bytes(pf, header_change={"end_header": None}))
        c.single(fmt, K, ".ply", "missing_x", ply_bytes(pf, header_change={"property float x": None}))
        c.single(fmt, K, ".ply", "bad_magic", b"plx" + base[3:])
        c.single(fmt, K, ".ply", "format_bogus", ply_bytes(pf, header_change={f"format {pf} 1.0": "format zip 1.0"}))
        c.single(fmt, K, ".ply", "format_version_2", ply_bytes(pf, header_change={f"format {pf} 1.0": f"format {pf} 2.0"}),
                 "either")
        c.single(fmt, K, ".ply", "element_unknown_huge",
                 ply_bytes(pf, header_change={"end_header": "element junk 1000000000000\nproperty int q\nend_header"}))
        c.single(fmt, K, ".ply", "trailing_garbage", ply_bytes(pf, body_extra=b"\x00garbage" * 4), "either")
        c.flips(fmt, K, ".ply", base, 8)
    be = ply_bytes("binary_big_endian")
    c.single("ply_binary_be", K, ".ply", "valid", be, "ok")
    c.truncations("ply_binary_be", K, ".ply", be, [len(be) - 20], n_random=2)
    c.single("ply_ascii", K, ".ply", "ascii_text_in_number",
             ply_bytes("ascii").replace(b"10.0 0.0 0.0", b"1x.0 0.0 0.0"))
    c.single("ply_ascii", K, ".ply", "ascii_short_face_line",
             ply_bytes("ascii").replace(b"3 1 2 3\n", b"3 1 2\n"))


def obj_bytes(points=None, faces=None, extra=""):
    points = TETRA_POINTS if points is None else points
    faces = TETRA_FACES if faces is None else faces
    s = "# SPACE=LPS\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in points)
    s += "".join("f " + " ".join(str(i + 1) if isinstance(i, int) else str(i) for i in f) + "\n" for f in faces)
    return (s + extra).encode()


def gen_obj(c):
    fmt, K, E = "obj", "mesh", ".obj"
    base = obj_bytes()
    c.single(fmt, K, E, "valid", base, "ok")
    c.single(fmt, K, E, "valid_negative_indices", obj_bytes(faces=[("-4", "-2", "-3"), ("-4", "-3", "-1"),
                                                                   ("-4", "-1", "-2"), ("-3", "-2", "-1")]), "ok")
    c.single(fmt, K, E, "valid_slashes", obj_bytes(faces=[("1//1", "3//1", "2//1"), ("1//1", "2//1", "4//1"),
                                                          ("1//1", "4//1", "3//1"), ("2//1", "3//1", "4//1")],
                                                   extra="vn 0 0 1\n"), "either")
    # OBJ has no counts: a cut at a line end is a smaller valid file, one inside a number another number
    c.truncations(fmt, K, E, base, [m.end() for m in re.finditer(b"\n", base)], n_random=2, either_from=0)
    for name, faces in [("index_0", [("0", "2", "3")]), ("index_5", [("1", "2", "5")]),
                        ("index_-5", [("-5", "1", "2")]), ("index_huge", [("1", "2", "99999999999")]),
                        ("index_text", [("a", "b", "c")]), ("index_float", [("1.5", "2", "3")]),
                        ("face_2_vertices", [("1", "2")]), ("face_1000_vertices", [tuple(["1", "2", "3"] * 333)]),
                        ("vt_missing", [("1/5", "2/5", "3/5")]), ("vn_missing", [("1//9", "2//9", "3//9")]),
                        ("index_int_min", [("-2147483648", "1", "2")])]:
        exp = "either" if name == "face_1000_vertices" else "error"
        c.single(fmt, K, E, name, obj_bytes(faces=[tuple(str(i + 1) for i in f) for f in TETRA_FACES[:3]] + faces), exp)
    c.single(fmt, K, E, "v_2_coords", base.replace(b"v 10.0 0.0 0.0", b"v 10.0 0.0"))
    c.single(fmt, K, E, "v_NaN", base.replace(b"v 10.0 0.0 0.0", b"v nan 0.0 0.0"))
    c.single(fmt, K, E, "v_Inf", base.replace(b"v 10.0 0.0 0.0", b"v inf 0.0 0.0"))
    c.single(fmt, K, E, "v_1e400", base.replace(b"v 10.0 0.0 0.0", b"v 1e400 0.0 0.0"))
    c.single(fmt, K, E, "v_text", base.replace(b"v 10.0 0.0 0.0", b"v ten 0.0 0.0"))
    c.single(fmt, K, E, "binary_junk", bytes(range(256)) * 4)
    c.single(fmt, K, E, "empty", b"")
    c.single(fmt, K, E, "no_faces", obj_bytes(faces=[]), "either")
    c.single(fmt, K, E, "long_line", base + b"# " + b"x" * 60000 + b"\n", "either")
    c.single(fmt, K, E, "mtllib_absolute", b"mtllib /etc/passwd\n" + base, "either")
    c.flips(fmt, K, E, base, 10)


def off_bytes(points=None, faces=None, counts=None, magic="OFF"):
    points = TETRA_POINTS if points is None else points
    faces = TETRA_FACES if faces is None else faces
    nv, nf = (len(points), len(faces)) if counts is None else counts
    s = f"{magic}\n# SPACE=LPS\n{nv} {nf} 6\n" + "".join(f"{x} {y} {z}\n" for x, y, z in points)
    s += "".join(f"{len(f)} " + " ".join(str(i) for i in f) + "\n" for f in faces)
    return s.encode()


def gen_off(c):
    fmt, K, E = "off", "mesh", ".off"
    base = off_bytes()
    c.single(fmt, K, E, "valid", base, "ok")
    c.truncations(fmt, K, E, base, [m.end() for m in re.finditer(b"\n", base)], n_random=2)
    for name, cnt in [("vcount_huge", (10 ** 12, 4)), ("vcount_-1", (-1, 4)), ("vcount_beyond", (100, 4)),
                      ("fcount_huge", (4, 10 ** 10)), ("fcount_beyond", (4, 100)), ("fcount_-4", (4, -4)),
                      ("counts_text", ("four", 4))]:
        c.single(fmt, K, E, name, off_bytes(counts=cnt))
    for name, faces in [("index_out_of_range", [(1, 2, 9)]), ("index_negative", [(1, 2, -1)]),
                        ("face_0_vertices", [()]), ("face_2_vertices", [(1, 2)])]:
        exp = "either" if name in ("face_0_vertices", "face_2_vertices") else "error"
        c.single(fmt, K, E, name, off_bytes(faces=TETRA_FACES[:3] + faces), exp)
    c.single(fmt, K, E, "face_count_huge", base.replace(b"3 1 2 3\n", b"2000000000 1 2 3\n"))
    c.single(fmt, K, E, "face_count_-3", base.replace(b"3 1 2 3\n", b"-3 1 2 3\n"))
    c.single(fmt, K, E, "point_NaN", off_bytes(points=[(NAN, 0, 0)] + TETRA_POINTS[1:]))
    c.single(fmt, K, E, "point_2_coords", base.replace(b"10.0 0.0 0.0\n", b"10.0 0.0\n"))
    c.single(fmt, K, E, "magic_bad", off_bytes(magic="OF"))
    c.single(fmt, K, E, "magic_coff", off_bytes(magic="COFF"), "either")
    c.single(fmt, K, E, "magic_4off", off_bytes(magic="4OFF"), "either")
    c.single(fmt, K, E, "binary_off", b"OFF BINARY\n" + struct.pack(">iii", 4, 4, 0) + bytes(20), "either")
    c.single(fmt, K, E, "empty", b"")
    c.flips(fmt, K, E, base, 10)


def stl_binary(points=None, faces=None, count=None, header=None):
    points = TETRA_POINTS if points is None else points
    faces = TETRA_FACES if faces is None else faces
    header = (b"SPACE=LPS binary fuzz corpus" if header is None else header).ljust(80, b" ")[:80]
    n = len(faces) if count is None else count
    body = b""
    for f in faces:
        body += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *points[i]) for i in f) + b"\0\0"
    return header + struct.pack("<I", n & 0xFFFFFFFF) + body


def stl_ascii(points=None, faces=None, end=True):
    points = TETRA_POINTS if points is None else points
    faces = TETRA_FACES if faces is None else faces
    s = "solid SPACE=LPS\n"
    for f in faces:
        s += " facet normal 0 0 0\n  outer loop\n"
        for i in f:
            s += "   vertex {} {} {}\n".format(*points[i])
        s += "  endloop\n endfacet\n"
    if end:
        s += "endsolid SPACE=LPS\n"
    return s.encode()


def gen_stl(c):
    K = "mesh"
    fmt, E = "stl_binary", ".stl"
    base = stl_binary()
    c.single(fmt, K, E, "valid", base, "ok")
    c.single(fmt, K, E, "valid_header_says_solid", stl_binary(header=b"solid but binary"), "ok")
    c.truncations(fmt, K, E, base, [80, 84, 134, 184], n_random=3)
    for name, n in [("count_beyond", 100), ("count_huge", 2 ** 32 - 1), ("count_0", 0), ("count_3", 3),
                    ("count_2^31", 2 ** 31)]:
        c.single(fmt, K, E, name, stl_binary(count=n))
    c.single(fmt, K, E, "extra_bytes", base + b"xyz", "either")
    c.single(fmt, K, E, "point_NaN", stl_binary(points=[(NAN, 0, 0)] + TETRA_POINTS[1:]))
    c.single(fmt, K, E, "point_Inf", stl_binary(points=[(0, -INF, 0)] + TETRA_POINTS[1:]))
    c.single(fmt, K, E, "degenerate_all", stl_binary(points=[(1, 1, 1)] * 4), "either")
    c.flips(fmt, K, E, base, 8)
    fmt = "stl_ascii"
    base = stl_ascii()
    c.single(fmt, K, E, "valid", base, "ok")
    c.truncations(fmt, K, E, base, [16, 40, 60, 100, len(base) - 10], n_random=3,
                  either_from=base.rindex(b"endfacet") + 9)
    c.single(fmt, K, E, "no_endsolid", stl_ascii(end=False), "either")
    c.single(fmt, K, E, "vertex_text", base.replace(b"vertex 10.0 0.0 0.0", b"vertex ten 0.0 0.0", 1))
    c.single(fmt, K, E, "vertex_NaN", base.replace(b"vertex 10.0 0.0 0.0", b"vertex nan 0.0 0.0", 1))
    c.single(fmt, K, E, "vertex_2_coords", base.replace(b"vertex 10.0 0.0 0.0", b"vertex 10.0 0.0", 1))
    c.single(fmt, K, E, "facet_2_vertices", re.sub(rb"   vertex [^\n]*\n  endloop", b"  endloop", base, count=1))
    c.single(fmt, K, E, "facet_4_vertices", base.replace(b"  endloop", b"   vertex 1 1 1\n  endloop", 1))
    c.single(fmt, K, E, "garbage_after_solid", b"solid x\n" + bytes(range(256)) * 2)
    c.single(fmt, K, E, "solid_only", b"solid\n")
    c.flips(fmt, K, E, base, 8)


def vtk_legacy(points=None, faces=None, binary=False, npoints=None, npolys=None, size=None, dtype="float",
               header="SPACE=LPS", version="# vtk DataFile Version 4.2", dataset="POLYDATA", tail=b""):
    points = TETRA_POINTS if points is None else points
    faces = TETRA_FACES if faces is None else faces
    np_ = len(points) if npoints is None else npoints
    nf = len(faces) if npolys is None else npolys
    sz = sum(len(f) + 1 for f in faces) if size is None else size
    out = f"{version}\n{header}\n{'BINARY' if binary else 'ASCII'}\nDATASET {dataset}\nPOINTS {np_} {dtype}\n".encode()
    if binary:
        out += b"".join(struct.pack(">3f", *p) for p in points) + b"\n"
    else:
        out += "".join(f"{x} {y} {z}\n" for x, y, z in points).encode()
    out += f"POLYGONS {nf} {sz}\n".encode()
    if binary:
        out += b"".join(struct.pack(">i" + "i" * len(f), len(f), *f) for f in faces) + b"\n"
    else:
        out += "".join(f"{len(f)} " + " ".join(str(i) for i in f) + "\n" for f in faces).encode()
    return out + tail


def gen_vtk(c):
    K, E = "mesh", ".vtk"
    for fmt, binary in [("vtk_ascii", False), ("vtk_binary", True)]:
        base = vtk_legacy(binary=binary)
        c.single(fmt, K, E, "valid", base, "ok")
        c.truncations(fmt, K, E, base, [m.end() for m in re.finditer(b"\n", base[:120])] + [len(base) - 30],
                      n_random=3)
        v = lambda **kw: vtk_legacy(binary=binary, **kw)
        for name, kw in [("npoints_huge", dict(npoints=10 ** 12)), ("npoints_-1", dict(npoints=-1)),
                         ("npoints_beyond", dict(npoints=400)), ("npolys_huge", dict(npolys=10 ** 11)),
                         ("npolys_beyond", dict(npolys=40)), ("npolys_-1", dict(npolys=-1)),
                         ("size_mismatch_small", dict(size=5)), ("size_mismatch_big", dict(size=1000)),
                         ("size_huge", dict(size=2 ** 40)),
                         ("index_out_of_range", dict(faces=TETRA_FACES[:3] + [(1, 2, 40)])),
                         ("index_negative", dict(faces=TETRA_FACES[:3] + [(1, 2, -3)])),
                         ("cell_1000_points", dict(faces=TETRA_FACES[:3] + [tuple([1, 2, 3] * 333) + (1,)])),
                         ("dtype_bogus", dict(dtype="quad")), ("dtype_double_mismatch", dict(dtype="double")),
                         ("point_NaN", dict(points=[(NAN, 0, 0)] + TETRA_POINTS[1:])),
                         ("version_bad", dict(version="# vtk DataFile Version x.y")),
                         ("version_missing", dict(version="# hello")),
                         ("dataset_bogus", dict(dataset="TRIANGLES")),
                         ("point_data_count_wrong", dict(tail=b"POINT_DATA 100\nSCALARS s float 1\nLOOKUP_TABLE default\n1 2 3\n")),
                         ("cell_data_huge", dict(tail=b"CELL_DATA 1000000000\nSCALARS s float 1\nLOOKUP_TABLE default\n1\n")),
                         ("normals_short", dict(tail=b"POINT_DATA 4\nNORMALS n float\n0 0 1\n"))]:
            exp = "either" if name in ("cell_1000_points", "version_bad") else "error"
            if name == "dtype_double_mismatch" and not binary:
                exp = "ok"
            c.single(fmt, K, E, name, v(**kw), exp)
        c.single(fmt, K, E, "dataset_unstructured", v(dataset="UNSTRUCTURED_GRID"), "either")
        c.single(fmt, K, E, "header_huge", base.replace(b"SPACE=LPS", b"S" * 5000), "either")
        c.flips(fmt, K, E, base, 10)
    c.single("vtk_ascii", K, E, "ascii_text_in_number", vtk_legacy().replace(b"10.0 0.0 0.0", b"1e 0.0 0.0"))


def vtp_xml(points=None, faces=None, npoints=None, npolys=None, offsets=None, fmt="ascii", ptype="Float32",
            conn=None, extra_piece=""):
    points = TETRA_POINTS if points is None else points
    faces = TETRA_FACES if faces is None else faces
    npt = len(points) if npoints is None else npoints
    npl = len(faces) if npolys is None else npolys
    offs = offsets if offsets is not None else list(np.cumsum([len(f) for f in faces]))
    conn = conn if conn is not None else [i for f in faces for i in f]
    if fmt == "ascii":
        pts = " ".join(f"{x} {y} {z}" for x, y, z in points)
        cs = " ".join(str(i) for i in conn)
        os_ = " ".join(str(int(o)) for o in offs)
    else:
        def b64(arr, t):
            raw = np.asarray(arr, dtype=t).tobytes()
            return base64.b64encode(struct.pack("<I", len(raw)) + raw).decode()
        pts = b64([p for pt in points for p in pt], "<f4")
        cs = b64(conn, "<i4")
        os_ = b64([int(o) for o in offs], "<i4")
    return f"""<?xml version="1.0"?>
<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian" header_type="UInt32">
  <PolyData>
    <Piece NumberOfPoints="{npt}" NumberOfVerts="0" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="{npl}">
      <Points>
        <DataArray type="{ptype}" NumberOfComponents="3" format="{fmt}">{pts}</DataArray>
      </Points>
      <Polys>
        <DataArray type="Int32" Name="connectivity" format="{fmt}">{cs}</DataArray>
        <DataArray type="Int32" Name="offsets" format="{fmt}">{os_}</DataArray>
      </Polys>{extra_piece}
    </Piece>
  </PolyData>
</VTKFile>
""".encode()


def gen_vtp(c):
    K, E = "mesh", ".vtp"
    for fmt, f in [("vtp_ascii", "ascii"), ("vtp_binary", "binary")]:
        base = vtp_xml(fmt=f)
        c.single(fmt, K, E, "valid", base, "ok")
        c.truncations(fmt, K, E, base, [22, 100, 250, 400, len(base) - 30], n_random=3)
        x = lambda **kw: vtp_xml(fmt=f, **kw)
        for name, kw in [("npoints_huge", dict(npoints=10 ** 12)), ("npoints_-1", dict(npoints=-1)),
                         ("npoints_beyond", dict(npoints=400)), ("npolys_huge", dict(npolys=10 ** 10)),
                         ("npolys_beyond", dict(npolys=40)),
                         ("conn_out_of_range", dict(conn=[0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 44])),
                         ("conn_negative", dict(conn=[0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, -4])),
                         ("offsets_decreasing", dict(offsets=[3, 9, 6, 12])),
                         ("offsets_beyond", dict(offsets=[3, 6, 9, 120])),
                         ("offsets_huge", dict(offsets=[3, 6, 9, 2 ** 31 - 1])),
                         ("point_type_bogus", dict(ptype="Float7")),
                         ("point_NaN", dict(points=[(NAN, 0, 0)] + TETRA_POINTS[1:]))]:
            c.single(fmt, K, E, name, x(**kw))
        c.single(fmt, K, E, "not_xml", b"hello world\n" * 10)
        c.single(fmt, K, E, "wrong_type_imagedata", base.replace(b'type="PolyData"', b'type="ImageData"'))
        c.single(fmt, K, E, "unclosed_tags", base[:base.index(b"</Polys>")])
        c.flips(fmt, K, E, base, 8)
    b = vtp_xml(fmt="binary")
    c.single("vtp_binary", K, E, "b64_garbage", re.sub(rb'format="binary">[^<]*<', b'format="binary">!!!!****<', b,
                                                       count=1))
    huge_hdr = base64.b64encode(struct.pack("<I", 0xFFFFFFF0) + bytes(48)).decode().encode()
    c.single("vtp_binary", K, E, "b64_header_huge",
             re.sub(rb'format="binary">[^<]*<', b'format="binary">' + huge_hdr + b"<", b, count=1))
    c.single("vtp_binary", K, E, "appended_bad_offset", vtp_xml(fmt="ascii").replace(
        b'format="ascii">0.0 0.0 0.0', b'format="appended" offset="99999">0.0 0.0 0.0', 1))


def fs_surface_bytes(corpus, with_volume_info=True, points=None, faces=None):
    from nibabel.freesurfer.io import write_geometry
    tmp = os.path.join(corpus.root, "tmp_fs_surface")
    vi = None
    if with_volume_info:
        vi = {"head": np.array([2, 0, 20], dtype=np.int32), "valid": "1  # volume info valid",
              "filename": "vol.nii", "volume": np.array([256, 256, 256]),
              "voxelsize": np.array([1.0, 1.0, 1.0]), "xras": np.array([-1.0, 0.0, 0.0]),
              "yras": np.array([0.0, 0.0, -1.0]), "zras": np.array([0.0, 1.0, 0.0]),
              "cras": np.array([1.5, -20.25, 12.0])}
    pts = np.array(TETRA_POINTS if points is None else points, dtype=np.float32)
    fcs = np.array(TETRA_FACES if faces is None else faces, dtype=np.int32)
    write_geometry(tmp, pts, fcs, create_stamp="created by fuzz corpus", volume_info=vi)
    with open(tmp, "rb") as f:
        data = f.read()
    os.remove(tmp)
    return data


def gen_fs_surface(c):
    fmt, K, E = "fssurf", "mesh", ".white"
    base = fs_surface_bytes(c)
    plain = fs_surface_bytes(c, with_volume_info=False)
    stamp_end = base.index(b"\n\n") + 2
    nv_at = stamp_end
    v_at = nv_at + 8
    f_at = v_at + 48
    foot = f_at + 48
    c.single(fmt, K, E, "valid", base, "ok")
    c.single(fmt, K, E, "valid_no_volume_info", plain, "ok")
    c.single(fmt, K, E, "valid_one_newline", base[:stamp_end - 1] + base[stamp_end:], "either")
    head210 = bytearray(base)
    struct.pack_into(">iii", head210, foot, 2, 1, 20)
    c.single(fmt, K, E, "valid_real_ras", bytes(head210), "ok")
    c.truncations(fmt, K, E, base, [3, 10, stamp_end, nv_at + 4, v_at, v_at + 20, f_at, f_at + 20, foot,
                                    foot + 12, foot + 40], n_random=3, either_from=foot)
    c.single(fmt, K, E, "magic_quad_ffffff", b"\xff\xff\xff" + base[3:], "either")
    c.single(fmt, K, E, "magic_ffffd", b"\xff\xff\xfd" + base[3:], "either")
    c.single(fmt, K, E, "magic_bad", b"\x00\x01\x02" + base[3:])
    c.single(fmt, K, E, "stamp_unterminated", b"\xff\xff\xfe" + b"created by" + b"x" * 2000)
    for name, nv, nf in [("vcount_huge", 2 ** 31 - 1, 4), ("vcount_-1", -1, 4), ("vcount_beyond", 100, 4),
                         ("fcount_huge", 4, 2 ** 31 - 1), ("fcount_-1", 4, -1), ("fcount_beyond", 4, 100),
                         ("vcount_0", 0, 4)]:
        c.single(fmt, K, E, name, patched(base, nv_at, ">ii", (nv, nf)))
    c.single(fmt, K, E, "index_out_of_range", patched(base, f_at + 44, ">i", 77))
    c.single(fmt, K, E, "index_negative", patched(base, f_at + 44, ">i", -1))
    c.single(fmt, K, E, "point_NaN", patched(base, v_at + 12, ">f", NAN))
    c.single(fmt, K, E, "point_Inf", patched(base, v_at + 12, ">f", INF))
    c.single(fmt, K, E, "footer_head_garbage", patched(base, foot, ">iii", (7, 7, 7)), "either")
    c.single(fmt, K, E, "footer_cras_NaN", base.replace(b"cras   = 1.5", b"cras   = nan"), "either")
    c.single(fmt, K, E, "footer_cras_text", base.replace(b"cras   = 1.5", b"cras   = abc"), "either")
    c.single(fmt, K, E, "footer_huge_line", base + b"x" * 40000, "either")
    c.flips(fmt, K, E, base, 10)


def gifti_bytes(encoding="ASCII", points=None, faces=None):
    import nibabel as nib
    from nibabel.gifti import GiftiDataArray, GiftiImage
    pts = np.array(TETRA_POINTS if points is None else points, dtype=np.float32)
    fcs = np.array(TETRA_FACES if faces is None else faces, dtype=np.int32)
    enc = {"ASCII": "GIFTI_ENCODING_ASCII", "B64": "GIFTI_ENCODING_B64BIN", "GZ": "GIFTI_ENCODING_B64GZ"}[encoding]
    a = GiftiDataArray(pts, intent="NIFTI_INTENT_POINTSET", datatype="NIFTI_TYPE_FLOAT32", encoding=enc)
    b = GiftiDataArray(fcs, intent="NIFTI_INTENT_TRIANGLE", datatype="NIFTI_TYPE_INT32", encoding=enc)
    img = GiftiImage(darrays=[a, b])
    del nib
    return img.to_xml()


def gen_gifti(c):
    fmt, K, E = "gifti", "mesh", ".gii"
    base = gifti_bytes("ASCII")
    c.single(fmt, K, E, "valid_ascii", base, "ok")
    b64 = gifti_bytes("B64")
    gzb = gifti_bytes("GZ")
    c.single(fmt, K, E, "valid_base64", b64, "ok")
    c.single(fmt, K, E, "valid_gzip_base64", gzb, "ok")
    c.single(fmt, K, E, "valid_legacy_encoding_name",
             b64.replace(b'Encoding="Base64Binary"', b'Encoding="GIFTI_ENCODING_B64BIN"'), "ok")
    c.truncations(fmt, K, E, base, [40, 200, base.index(b"<Data>") + 6, base.rindex(b"<Data>") + 10,
                                    len(base) - 20], n_random=3)
    rep = lambda b, a, z, n=1: b.replace(a, z, n)
    c.single(fmt, K, E, "dim0_huge", rep(base, b'Dim0="4"', b'Dim0="1000000000000"'))
    c.single(fmt, K, E, "dim0_beyond", rep(base, b'Dim0="4"', b'Dim0="400"'))
    c.single(fmt, K, E, "dim0_negative", rep(base, b'Dim0="4"', b'Dim0="-4"'))
    c.single(fmt, K, E, "dim1_2", rep(base, b'Dim1="3"', b'Dim1="2"'))
    c.single(fmt, K, E, "dims_huge_b64", rep(b64, b'Dim0="4"', b'Dim0="2000000000"'))
    c.single(fmt, K, E, "dims_huge_gz", rep(gzb, b'Dim0="4"', b'Dim0="2000000000"'))
    c.single(fmt, K, E, "dimensionality_5", rep(base, b'Dimensionality="2"', b'Dimensionality="5"'))
    c.single(fmt, K, E, "datatype_bogus", rep(base, b'DataType="NIFTI_TYPE_FLOAT32"', b'DataType="NIFTI_TYPE_FLOAT99"'))
    c.single(fmt, K, E, "datatype_uint8_points", rep(b64, b'DataType="NIFTI_TYPE_FLOAT32"', b'DataType="NIFTI_TYPE_UINT8"'))
    c.single(fmt, K, E, "encoding_bogus", rep(base, b'Encoding="ASCII"', b'Encoding="Rot13"'))
    c.single(fmt, K, E, "encoding_mismatch", rep(base, b'Encoding="ASCII"', b'Encoding="Base64Binary"'))
    c.single(fmt, K, E, "b64_bad_chars", re.sub(rb"<Data>[^<]*</Data>", b"<Data>!!**%%</Data>", b64, count=1))
    c.single(fmt, K, E, "b64_short", re.sub(rb"<Data>([^<]{8})[^<]*</Data>", rb"<Data>\1</Data>", b64, count=1))
    c.single(fmt, K, E, "gz_garbage", re.sub(rb"<Data>[^<]*</Data>", b"<Data>" + base64.b64encode(bytes(40)) +
                                                b"</Data>", gzb, count=1))
    c.single(fmt, K, E, "gz_inflates_huge", re.sub(rb"<Data>[^<]*</Data>", b"<Data>" + base64.b64encode(
        zlib.compress(bytes(8 * 1024 * 1024))) + b"</Data>", gzb, count=1))
    c.single(fmt, K, E, "index_out_of_range", base.replace(b"1 2 3\n", b"1 2 33\n") if b"1 2 3\n" in base
             else rep(base, b"1 2 3", b"1 2 33"))
    c.single(fmt, K, E, "index_negative", rep(base, b"1 2 3", b"1 2 -3"))
    c.single(fmt, K, E, "point_NaN", rep(base, b"10.000000", b"nan", 1))
    c.single(fmt, K, E, "ascii_too_few", re.sub(rb"(<Data>)[^<]*(</Data>)", rb"\g<1>1 2 3\g<2>", base, count=1))
    c.single(fmt, K, E, "ascii_text", re.sub(rb"(<Data>)[^<]*(</Data>)", rb"\g<1>a b c d e f g h i j k l\g<2>",
                                             base, count=1))
    c.single(fmt, K, E, "no_triangles", re.sub(rb"<DataArray[^>]*NIFTI_INTENT_TRIANGLE.*</DataArray>", b"",
                                               base, flags=re.S), "either")
    c.single(fmt, K, E, "no_points", re.sub(rb'<DataArray[^>]*Intent="NIFTI_INTENT_POINTSET".*?</DataArray>', b"",
                                            base, flags=re.S))
    c.single(fmt, K, E, "endian_big_mismatch", rep(b64, b'Endian="LittleEndian"', b'Endian="BigEndian"', 2),
             "either")
    c.single(fmt, K, E, "column_major", rep(base, b'ArrayIndexingOrder="RowMajorOrder"',
                                            b'ArrayIndexingOrder="ColumnMajorOrder"', 2), "either")
    c.single(fmt, K, E, "not_xml", b"\x00\x01gifti?")
    c.single(fmt, K, E, "xml_entity_bomb", b'<?xml version="1.0"?><!DOCTYPE g [<!ENTITY a "aaaaaaaaaa">'
             b'<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;"><!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">'
             b'<!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;"><!ENTITY e "&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;">'
             b'<!ENTITY f "&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;"><!ENTITY g "&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;">]>'
             b'<GIFTI Version="1.0" NumberOfDataArrays="0"><MetaData><MD><Name>x</Name><Value>&g;</Value>'
             b'</MD></MetaData></GIFTI>')

    ext_raw = np.array(TETRA_POINTS, dtype="<f4").tobytes()
    fcs_raw = np.array(TETRA_FACES, dtype="<i4").tobytes()

    def external(name, pts_file, files, expect="error", offset=0):
        xml = re.sub(rb'Encoding="ASCII"', b'Encoding="ExternalFileBinary"', base)
        xml = xml.replace(b'ExternalFileName=""', b'ExternalFileName="%s"' % pts_file.encode(), 1)
        xml = xml.replace(b'ExternalFileName=""', b'ExternalFileName="faces.dat"', 1)
        xml = xml.replace(b'ExternalFileOffset="0"', b'ExternalFileOffset="%d"' % offset, 1)
        xml = re.sub(rb"<Data>[^<]*</Data>", b"<Data></Data>", xml)
        fl = {"surf.gii": xml, "faces.dat": fcs_raw}
        fl.update(files)
        c.add(fmt, K, name, fl, "surf.gii", expect)

    if b'ExternalFileName=""' in base:
        external("external_valid", "points.dat", {"points.dat": ext_raw}, "ok")
        external("external_missing", "points.dat", {})
        external("external_short", "points.dat", {"points.dat": ext_raw[:20]})
        external("external_offset_past", "points.dat", {"points.dat": ext_raw}, offset=1000)
        external("external_offset_negative", "points.dat", {"points.dat": ext_raw}, offset=-8)
        out = c.outside("gifti_outside.dat", ext_raw)
        external("external_absolute", out, {})
        external("external_dotdot", "../../outside/gifti_outside.dat", {})
        external("external_dev_zero", "/dev/zero", {})
    c.flips(fmt, K, E, base, 10)


# ----------------------------------------------------------------------------------------------

GENERATORS = [gen_nifti1, gen_nifti1_gz, gen_nifti2, gen_mgh, gen_mgz, gen_inr, gen_inr_gz, gen_nrrd,
              gen_nhdr, gen_mha, gen_mhd, gen_png, gen_tiff, gen_dicom, gen_ply, gen_obj, gen_off, gen_stl,
              gen_vtk, gen_vtp, gen_fs_surface, gen_gifti]


def write_refs(root):
    """A valid 16³ image (1 mm, origin (-3,-3,-3) LPS) and the tetrahedron: the second inputs of
    compare and overlay."""
    import nibabel as nib
    os.makedirs(os.path.join(root, "refs"), exist_ok=True)
    arr = np.zeros((16, 16, 16), dtype=np.int16)
    arr[3:13, 3:13, 3:13] = 100
    aff = np.diag([-1.0, -1.0, 1.0, 1.0])  # LPS direction = identity
    aff[:3, 3] = [3.0, 3.0, -3.0]  # RAS of LPS (-3, -3, -3)
    img = nib.Nifti1Image(arr, aff)
    img.set_qform(aff, 1)
    img.set_sform(aff, 1)
    img.header.set_slope_inter(1.0, 0.0)
    b = patched(img.to_bytes(), 112, "<ff", (1.0, 0.0))
    with open(os.path.join(root, "refs", "image.nii"), "wb") as f:
        f.write(b)
    with open(os.path.join(root, "refs", "mesh.off"), "wb") as f:
        f.write(off_bytes())
    return {"image": "refs/image.nii", "mesh": "refs/mesh.off"}


# Corpus formats → libFuzzer target (tests/fuzz/targets/<target>_fuzz.cpp) whose seeds they give.
SEED_TARGETS = {
    "nifti1": "nifti", "nifti1gz": "nifti", "nifti2": "nifti", "mgh": "mgh", "mgz": "mgh", "inr": "inr",
    "inrgz": "inr", "mha": "metaimage", "mhd": "metaimage", "nrrd": "nrrd", "nhdr": "nrrd", "png": "png",
    "ply_ascii": "ply", "ply_binary": "ply", "ply_binary_be": "ply", "obj": "obj", "off": "off",
    "vtk_ascii": "vtk_legacy", "vtk_binary": "vtk_legacy", "vtp_ascii": "vtp", "vtp_binary": "vtp",
    "fssurf": "freesurfer", "gifti": "gifti",
}


def write_seeds(root, cases, seeds_dir):
    """Copies the main file of every valid control into seeds_dir/<target>/seed-<format>-<mutation>
    (the header file for detached formats): the fuzzers' starting corpus and the replay inputs."""
    n = 0
    for case in cases:
        target = SEED_TARGETS.get(case["format"])
        path = os.path.join(root, case["path"])
        if case["expect"] != "ok" or not target or not os.path.isfile(path):
            continue
        with open(path, "rb") as f:
            data = f.read()
        folder = os.path.join(seeds_dir, target)
        os.makedirs(folder, exist_ok=True)
        with open(os.path.join(folder, f"seed-{case['format']}-{case['mutation']}"), "wb") as f:
            f.write(data)
        n += 1
    return n


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", help="output folder (emptied first if it holds a previous corpus)")
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--only", help="comma-separated generator names (e.g. nifti1,ply)")
    ap.add_argument("--seeds", help="also copy the valid controls into SEEDS/<fuzz target>/")
    args = ap.parse_args()
    t0 = time.time()
    root = os.path.abspath(args.out)
    if os.path.exists(os.path.join(root, "manifest.json")):
        shutil.rmtree(root)
    elif os.path.exists(root) and os.listdir(root):
        sys.exit(f"make_corpus: '{root}' exists, is not empty and holds no manifest.json; refusing to clear it")
    os.makedirs(root, exist_ok=True)
    c = Corpus(root, args.seed)
    only = set(args.only.split(",")) if args.only else None
    for g in GENERATORS:
        name = g.__name__[4:]
        if only and name not in only:
            continue
        g(c)
    refs = write_refs(root)
    manifest = {"seed": args.seed, "refs": refs, "cases": c.cases}
    with open(os.path.join(root, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    if args.seeds:
        print(f"make_corpus: {write_seeds(root, c.cases, args.seeds)} seeds -> {args.seeds}")
    n_ok = sum(1 for x in c.cases if x["expect"] == "ok")
    print(f"make_corpus: {len(c.cases)} cases ({n_ok} valid controls) in {time.time() - t0:.1f} s -> {root}")
    for fmt, n in c.counts.items():
        print(f"  {fmt:14s} {n}")


if __name__ == "__main__":
    main()
