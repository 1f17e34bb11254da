"""A detection frame stored into the `PoseBoard`'s arrays in one compiled call (numba; pure).

`store_frame` is what `soccer.control.inbox.PoseBoard` does with a frame or one pose: the rows
of this instance's robots stored in frame order (a robot twice in one frame: the later row
wins, as one pose after the other would), a row older than what is held dropped and
counted, then the completeness check (`PoseBoard._complete`). One call instead of a dozen
array operations: on the hot path each of those costs 5-10x more after the 16 ms between
frames than back to back (docs/topics.md, "The hot path").
Times in s (t_capture wall, now monotonic), poses (x m, y m, theta rad).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def store_frame(rows, tc, cam, now, slot_of, pose, t_capture, arrival, camera, expected,  # type: ignore[no-untyped-def]
                frame_tc, by_camera):
    """rows (K, 4): robot id, x, y, theta of one frame taken at `tc` by camera `cam`;
    slot_of[id]: the board's slot (-1: not ours); frame_tc[0]: the last complete frame's
    t_capture (updated). Returns (ours, out_of_order, complete): rows of our robots,
    those dropped as older than held, and whether every expected robot has this frame
    (or, `by_camera`, was last seen by `cam`: a whole camera frame, not one pose)."""
    ours = 0
    late = 0
    stored = False
    for k in range(rows.shape[0]):
        rid = int(rows[k, 0])
        if rid < 0 or rid >= slot_of.shape[0] or slot_of[rid] < 0:
            continue
        i = slot_of[rid]
        ours += 1
        if tc < t_capture[i]:
            late += 1
            continue
        pose[i, 0] = rows[k, 1]
        pose[i, 1] = rows[k, 2]
        pose[i, 2] = rows[k, 3]
        t_capture[i] = tc
        arrival[i] = now
        camera[i] = cam
        stored = True
    if not stored or tc <= frame_tc[0]:
        return ours, late, False
    seen = False
    for i in range(expected.shape[0]):
        if expected[i]:
            seen = True
            if not (t_capture[i] == tc or (by_camera and camera[i] == cam)):
                return ours, late, False
    if seen:
        frame_tc[0] = tc
    return ours, late, seen
