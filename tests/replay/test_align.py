"""Recording chunks from separate IMU, magnetometer and truth streams (`replay.formats.align`),
against a sample-by-sample reference: the magnetometer held from its latest message at or before
each IMU stamp, the truth only where its stamp is the IMU's."""

import numpy as np

from replay.formats import align


def reference_mag(t_imu, t_mag, v_mag):
    out = np.full((t_imu.size, 3), np.nan)
    order = np.argsort(t_mag, kind="stable")
    t_mag, v_mag = t_mag[order], v_mag[order]
    for i, t in enumerate(t_imu):
        at = np.nonzero(t_mag <= t)[0]
        if at.size:
            out[i] = v_mag[at[-1]]  # the last of equal stamps, as they came
    return out


def joined(chunks):
    return (
        np.concatenate([c.meta["t_ns"] for c in chunks]),
        np.concatenate([c.mag for c in chunks]),
    )


def test_magnetometer_batches_out_of_order_and_interleaved_are_held_as_a_reference_would():
    rng = np.random.default_rng(4)
    t_imu = np.arange(0, 20_000, 10, dtype=np.int64)  # 100 Hz of ns, for brevity
    t_mag = rng.integers(-50, 20_000, 700).astype(np.int64)
    t_mag[::37] = t_mag[1::37][: t_mag[::37].size]  # equal stamps too
    v_mag = rng.normal(size=(t_mag.size, 3))
    a = align.Aligner({"imu", "mag"}, 256, {})
    chunks = []
    sent = np.zeros(t_mag.size, dtype=bool)
    arrival = []  # equal stamps are held in the order they came
    for start in range(0, t_imu.size, 100):
        stop = start + 100
        # every magnetometer message up to a little past these IMU samples, in shuffled batches
        due = np.nonzero(~sent & (t_mag <= t_imu[stop - 1] + 30))[0]
        sent[due] = True
        for piece in np.array_split(rng.permutation(due), 3):
            if piece.size:
                a.add("mag", t_mag[piece], v_mag[piece])
                arrival += piece.tolist()
        a.add("imu", t_imu[start:stop], np.zeros((stop - start, 3)), np.zeros((stop - start, 3)))
        chunks += list(a.chunks())
    chunks += list(a.chunks(final=True))
    t, mag = joined(chunks)
    np.testing.assert_array_equal(t, t_imu)
    np.testing.assert_array_equal(mag, reference_mag(t_imu, t_mag[arrival], v_mag[arrival]))


def test_a_stream_quiet_for_many_chunks_then_heard_again_is_read_on():
    # 16 chunks' backlog without a magnetometer or truth message: chunks are made without
    # waiting for it; its first message after that must be taken, not end the read
    for stream, width in (("mag", 3), ("truth", 4)):
        a = align.Aligner({"imu", stream}, 4, {})
        t = np.arange(64, dtype=np.int64) * 1000
        a.add("imu", t, np.zeros((64, 3)), np.zeros((64, 3)))
        first = list(a.chunks())
        assert first and sum(len(c.t) for c in first) <= 64
        a.add(stream, np.array([70_000]), np.ones((1, width)))
        a.add("imu", np.array([70_000]), np.zeros((1, 3)), np.zeros((1, 3)))
        rest = list(a.chunks(final=True))
        last = rest[-1]
        assert last.meta["t_ns"][-1] == 70_000
        held = last.mag if stream == "mag" else last.quat
        np.testing.assert_array_equal(held[-1], np.ones(width))
