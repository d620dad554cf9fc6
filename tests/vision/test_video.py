"""FrameStore: one forward decode, any-order reads, bounded memory, clear errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from extractor.vision.video import FrameStore, VideoError, working_size


def write_video(path: Path, n: int, size: tuple[int, int] = (320, 180), fps: float = 30.0) -> None:
    """Frame i shows a bright bar at a position that encodes i, readable after compression."""
    w, h = size
    writer = cv2.VideoWriter(str(path), int(cv2.VideoWriter_fourcc(*"MJPG")), fps, (w, h))
    assert writer.isOpened()
    for i in range(n):
        img = np.full((h, w, 3), 40, np.uint8)
        x = int((i + 0.5) * w / n)
        img[:, max(0, x - 1):x + 2] = 230
        writer.write(img)
    writer.release()


def bar_index(frame: np.ndarray, n: int) -> int:
    col = frame[:, :, 1].mean(0)
    x = int(np.argmax(col))
    return round(x * n / frame.shape[1] - 0.5)


@pytest.fixture
def clip(tmp_path: Path) -> Path:
    p = tmp_path / "clip.avi"
    write_video(p, 45)
    return p


def test_backward_serves_every_frame_in_reverse(clip: Path) -> None:
    with FrameStore(clip) as store:
        assert len(store) == 45
        assert store.info.duration_s == pytest.approx(1.5)
        seen = [(i, bar_index(f, 45)) for i, f in store.backward()]
    assert [i for i, _ in seen] == list(range(44, -1, -1))
    assert all(i == j for i, j in seen)


def test_spills_to_disk_beyond_the_memory_budget(clip: Path) -> None:
    frame_bytes = 320 * 180 * 3
    with FrameStore(clip) as held, \
            FrameStore(clip, memory_budget_bytes=10 * frame_bytes) as spilled:
        assert held.spilled_frames == 0
        assert spilled.spilled_frames == 35
        for i in (0, 9, 10, 30, 44):
            a, b = held[i].astype(int), spilled[i].astype(int)
            assert np.abs(a - b).mean() < 3.0  # JPEG at quality 95
        assert [i for i, _ in spilled.backward(start=12, stop=8)] == [12, 11, 10, 9, 8]


def test_working_resolution_is_640_wide_and_never_upscaled(tmp_path: Path) -> None:
    assert working_size(1920, 1080) == (640, 360)
    assert working_size(320, 240) == (320, 240)
    p = tmp_path / "big.avi"
    write_video(p, 31, size=(1280, 720))
    with FrameStore(p) as store:
        assert store[0].shape == (360, 640, 3)
        assert (store.info.width, store.info.height) == (1280, 720)


def test_missing_video(tmp_path: Path) -> None:
    with pytest.raises(VideoError, match="does not exist"):
        FrameStore(tmp_path / "nope.mp4")


def test_unreadable_video(tmp_path: Path) -> None:
    p = tmp_path / "junk.mp4"
    p.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(VideoError, match=r"cannot open|no decodable"):
        FrameStore(p)


def test_empty_video(tmp_path: Path) -> None:
    p = tmp_path / "empty.mp4"
    p.write_bytes(b"")
    with pytest.raises(VideoError, match=r"cannot open|no decodable"):
        FrameStore(p)


def test_video_shorter_than_a_second(tmp_path: Path) -> None:
    p = tmp_path / "short.avi"
    write_video(p, 20)
    with pytest.raises(VideoError, match="at least 1 s"):
        FrameStore(p)


def test_spilled_frames_are_the_jpeg_round_trip_of_each_frame_in_order(clip: Path) -> None:
    """The encoding pool writes frame i's bytes at frame i's offset (not a neighbour's)."""
    frame_bytes = 320 * 180 * 3
    with FrameStore(clip) as held, \
            FrameStore(clip, memory_budget_bytes=10 * frame_bytes, prefetch=0) as spilled:
        for i in range(len(held)):
            _ok, buf = cv2.imencode(".jpg", held[i], [cv2.IMWRITE_JPEG_QUALITY, 95])
            want = held[i] if i < 10 else cv2.imdecode(buf, cv2.IMREAD_COLOR)
            assert want is not None
            assert np.array_equal(spilled[i], want), i


def test_prefetched_reads_equal_plain_reads_in_any_order(clip: Path) -> None:
    """Decoding ahead of a backward or forward reader gives the same frames as decoding on
    request, also when the reader jumps about or reads a frame twice; each frame handed
    over is the caller's own."""
    budget = 10 * 320 * 180 * 3
    order = [*range(44, 20, -1), 3, 30, 29, 28, 7, *range(8, 45), 44, 44, 43, 12, 11, 10, 9]
    with FrameStore(clip, memory_budget_bytes=budget, prefetch=0) as plain, \
            FrameStore(clip, memory_budget_bytes=budget, prefetch=3) as ahead:
        for i in order:
            a = ahead[i]
            assert np.array_equal(a, plain[i]), i
            if i >= 10:  # spilled: a fresh array, writing it changes nothing stored
                a[:] = 0
        assert [bar_index(f, 45) for _, f in ahead.backward()] == list(range(44, -1, -1))
        assert len(ahead._ahead) <= 3
    assert ahead._ahead == {} and ahead._reader is None
