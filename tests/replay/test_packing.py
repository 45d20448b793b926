"""The byte stores the CDR and MCAP kernels are compiled with (`replay.formats.packing`): where
they write, what they refuse, and that a change to them is never hidden by numba's disk cache."""

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from numba import errors, njit

from replay.formats import ros_cdr
from replay.formats.packing import copy_in, store_le
from tests.compiles import run_counting_compiles

ROOT = Path(__file__).resolve().parents[2]


@njit
def _store(out, at, value):
    store_le(out, at, value)


@njit
def _copy(out, at, src):
    copy_in(out, at, src)


def test_each_store_writes_its_bytes_little_endian_at_any_offset_and_nothing_else():
    for value in (np.uint16(0xBEEF), np.int32(-2), np.uint32(7), np.int64(-(2**40) - 3), 1.5e-300):
        raw = np.asarray(value).astype(np.asarray(value).dtype.newbyteorder("<")).tobytes()
        for at in (0, 1, 3, 7, 13):
            out = np.full(24, 0xAA, dtype=np.uint8)
            _store(out, at, value)
            expected = np.full(24, 0xAA, dtype=np.uint8)
            expected[at : at + len(raw)] = np.frombuffer(raw, np.uint8)
            assert out.tobytes() == expected.tobytes(), (value, at)
    # an unsigned offset past 127 is an offset, not a negative one (gep sign-extends narrow ones)
    out = np.zeros(300, dtype=np.uint8)
    _store(out, np.uint8(200), np.uint16(0x0102))
    assert out[200] == 2 and out[201] == 1 and np.count_nonzero(out) == 2
    out = np.zeros(16, dtype=np.uint8)
    _copy(out, np.uint8(5), np.arange(1, 4, dtype=np.uint8))
    assert out.tolist() == [0] * 5 + [1, 2, 3] + [0] * 8


def test_the_stores_refuse_what_they_would_write_wrongly():
    # a read-only, a strided or a non-byte array would be written through as if it were a
    # writeable contiguous uint8 one: numba refuses to type the call instead
    frozen = np.zeros(8, dtype=np.uint8)
    frozen.flags.writeable = False
    for out in (frozen, np.zeros(16, dtype=np.uint8)[::2], np.zeros(8, dtype=np.int16)):
        with pytest.raises(errors.TypingError):
            _store(out, 0, np.int32(1))
    with pytest.raises(errors.TypingError):
        _store(np.zeros(8, dtype=np.uint8), 1.0, np.int32(1))  # a float offset


def test_encoding_into_a_read_only_buffer_is_refused_before_any_write():
    layout = ros_cdr.Layout.build(ros_cdr.VECTOR3_STAMPED, {"frame_id": "a"})
    data = bytes(layout.size)
    with pytest.raises(ValueError, match="writeable"):
        layout.encode_into(np.frombuffer(data, np.uint8), 0, layout.size, np.array([1]), {})
    assert data == bytes(layout.size)


def _encoded(root: Path, env: dict) -> str:
    """A Vector3Stamped's bytes as the kernels encode it, and how many kernels were compiled."""
    code = (
        "import numpy as np\n"
        "from replay.formats import ros_cdr\n"
        "layout = ros_cdr.Layout.build(ros_cdr.VECTOR3_STAMPED, {'frame_id': 'a'})\n"
        "row = layout.encode(np.array([5]), {'vector': np.array([[1.0, 2.0, 3.0]])})[0]"
    )
    return run_counting_compiles(root, env, code, "row.tobytes().hex()")


@pytest.mark.parametrize("where", ["beside the sources", "NUMBA_CACHE_DIR"])
def test_editing_the_stores_recompiles_the_kernels_that_use_them(tmp_path, where):
    for package in ("estimator", "drivers", "replay"):
        shutil.copytree(
            ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    if where == "NUMBA_CACHE_DIR":
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    first, compiled = _encoded(tmp_path, env).split()
    assert int(compiled) > 0
    assert _encoded(tmp_path, env) == f"{first} 0"  # loaded from the cache
    packing = tmp_path / "replay" / "formats" / "packing.py"
    text = packing.read_text()
    # the stores write nothing: the template's zeros stay where the stamp and the floats go
    broken = text.replace("builder.store(args[2], builder.bitcast(place, kind), align=1)", "pass")
    assert broken != text
    packing.write_text(broken)
    again, compiled = _encoded(tmp_path, env).split()
    assert int(compiled) > 0 and again != first
