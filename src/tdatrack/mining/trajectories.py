"""Post-processing raw tracks into training trajectories (the official miner has none).

Mining sees the whole video, so this runs offline:

1. link: a track that ends is joined to one that starts up to ``link_gap`` frames later where
   the first one's constant-velocity extrapolation lands, in camera-stabilised coordinates
   (the associator's cumulative Lucas–Kanade camera transforms), with a similar size — this
   bridges occlusions and detector dropouts that outlive the online tracker's buffer;
2. extend: trajectory ends grow with detections no track took (the frames before a track was
   born or confirmed);
3. per trajectory, in camera-stabilised coordinates when the camera is known: gaps up to
   ``max_gap`` frames are interpolated linearly in center and log-size (longer gaps stay
   holes); the ends grow by up to ``extrapolate`` frames along a constant-velocity line (the
   first and last frames a detector missed, inside the image and the video); Gaussian
   smoothing over time of center and log-size (a camera jerk is not smeared over the
   frames around it); then, back in the image: clipping, area and aspect filters, at least
   ``min_length`` frames with a fraction ``min_observed`` of them detections.

Ids are renumbered 1.. in order of first frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..boxes import iou_one_to_many
from ..errors import TdaError
from .association import RawTrack, linear_assignment


@dataclass
class PostConfig:
    min_length: int = 10  # frames in a trajectory (interpolated ones included)
    min_observed: float = 0.3  # fraction of those frames that are detections
    max_gap: int = 60  # gaps up to this are interpolated, longer ones stay holes (= link_gap: what linking bridged)
    interpolate: bool = True  # False: keep only the matched frames
    link_gap: int = 60  # max frames between tracklets joined by linking (0: no linking)
    # gate, in object sizes, at a 0-frame gap, growing by link_growth sizes per frame of gap: a
    # box half-hidden by the occluder at either end of a gap moves its center by up to a size
    # (the shipped models' mining, --legacy-post: 1.0 + 0.05 a frame, which broke targets in two
    # at occlusions)
    link_distance: float = 1.5
    link_growth: float = 0.1
    extend: int = 30  # frames a trajectory end may grow by with detections no track took (0: off)
    extend_iou: float = 0.5  # gate against the constant-velocity extrapolation
    extend_gap: int = 3  # missed frames tolerated while extending
    # frames each end may grow by along a constant-velocity line (center and log-size) fitted to
    # its last observed frames, where no detection was left to extend with; stops at the image
    # border (0: off). The detector misses the first and last frames of a target as often as any
    # others, and nothing else recovers them
    extrapolate: int = 10
    smooth_sigma: float = 1.5  # Gaussian smoothing over frames (0: off)
    min_area: float = 16.0  # px² (the official miner drops ≤ 10)
    max_area_frac: float = 0.5  # of the image area
    aspect: tuple[float, float] = (1 / 6, 6.0)  # w/h limits (NetTrack's demo filter)
    min_mean_score: float = 0.0
    stabilise: bool = True  # interpolate, extrapolate and smooth in camera-stabilised coordinates (when known)
    # a trajectory under min_observed is split at its longest gap and its dense parts kept, instead
    # of dropped whole (a sparse link can cost a target its trajectory). Off by default: on the
    # mining benchmark it adds 1 point of target coverage for 4 points of MOTA (more clutter kept)
    split_sparse: bool = False

    @classmethod
    def legacy(cls, **overrides) -> "PostConfig":
        """What the shipped models were mined with (``--legacy-post``): image coordinates and the
        narrower linking gate; ``overrides`` set the rest (their mining: max_gap=20, extrapolate=0)."""
        return cls(**{"stabilise": False, "link_distance": 1.0, "link_growth": 0.05, **overrides})

    @classmethod
    def none(cls) -> "PostConfig":
        """No post-processing at all (the official recipe): every matched frame kept as is."""
        return cls(min_length=1, min_observed=0.0, interpolate=False, link_gap=0, extend=0, extrapolate=0,
                   smooth_sigma=0.0,
                   min_area=10.0,
                   max_area_frac=1e9, aspect=(0.0, float("inf")), stabilise=False)


@dataclass
class Trajectory:
    track_id: int
    frames: np.ndarray  # (N,) int, 0-based, increasing
    boxes: np.ndarray  # (N, 4) x, y, w, h in image pixels
    scores: np.ndarray  # (N,) detection score; interpolated frames: interpolated score
    observed: np.ndarray  # (N,) bool: a detection was matched in that frame
    label: int = -1  # prompt phrase index

    def __len__(self) -> int:
        return len(self.frames)


def gauss_smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along time with point-reflected ends, so a moving box's first and last
    frames are not pulled towards their neighbours (plain edge padding would lag them)."""
    if sigma <= 0 or len(x) < 3:
        return x
    pad = int(min(len(x) - 1, np.ceil(3 * sigma)))
    left = 2 * x[:1] - x[pad:0:-1]
    right = 2 * x[-1:] - x[-2:-pad - 2:-1]
    y = gaussian_filter1d(np.concatenate([left, x, right]), sigma, axis=0, mode="nearest")
    return y[pad:pad + len(x)]


def _fill(frames: np.ndarray, values: np.ndarray, max_gap: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frames plus those in gaps of at most ``max_gap``, values linearly interpolated;
    observed mask."""
    full = np.arange(frames[0], frames[-1] + 1)
    nxt = np.searchsorted(frames, full)  # index of the first observed frame ≥ each frame
    prev = frames[np.maximum(nxt - 1, 0)]
    gap = frames[np.minimum(nxt, len(frames) - 1)] - prev - 1
    observed = np.isin(full, frames)
    full = full[observed | (gap <= max_gap)]
    out = np.stack([np.interp(full, frames, values[:, k]) for k in range(values.shape[1])], 1)
    return full, out, np.isin(full, frames)


def _stabilised(tr: RawTrack, cams: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames, centers and sizes (sqrt area) of a track in frame-0 coordinates."""
    f = np.asarray(tr.frames, int)
    b = np.asarray(tr.boxes, np.float64).reshape(-1, 4)
    st = np.concatenate([b[:, :2] + b[:, 2:] / 2, 0.5 * np.log(np.maximum(b[:, 2:3] * b[:, 3:4], 1e-6))], 1)
    st = np.concatenate([st, st[:, 2:3]], 1)  # log sqrt-area stands in for both log-sides
    if cams is not None:
        st = _camera_states(st, cams[np.clip(f, 0, len(cams) - 1)], inverse=True)
    return f, st[:, :2], np.exp(st[:, 2])


def _fit(f, c, at):
    """Least-squares line through the points (f, c): position at frame ``at`` and velocity."""
    if len(f) < 3 or f[-1] == f[0]:
        return c.mean(0), np.zeros(2)
    A = np.stack([f - at, np.ones(len(f))], 1).astype(np.float64)
    coef, *_ = np.linalg.lstsq(A, c, rcond=None)
    return coef[1], coef[0]


def link_tracklets(raw: list[RawTrack], cfg: PostConfig, camera=None) -> list[RawTrack]:
    """Join track ends to later track starts (one-to-one, min cost), repeated so chains form."""
    tracks = [RawTrack(t.track_id, list(t.frames), list(t.boxes), list(t.scores), dict(t.label_votes))
              for t in raw if t.frames]
    if cfg.link_gap <= 0 or len(tracks) < 2:
        return tracks
    cams = _as_cams(camera)
    for _ in range(4):
        info = []
        for t in tracks:
            f, c, size = _stabilised(t, cams)
            k = min(len(f), 10)
            end, vel = _fit(f[-k:], c[-k:], f[-1])
            start, _ = _fit(f[:k], c[:k], f[0])
            info.append((f[0], f[-1], end, vel, start, np.median(size[-k:]), np.median(size[:k]), t.label))
        n = len(tracks)
        cost = np.full((n, n), np.inf)
        for i, (_, last, end, vel, _, s_end, _, lab_i) in enumerate(info):
            for j, (first, _, _, _, start, _, s_start, lab_j) in enumerate(info):
                gap = first - last
                if i == j or gap < 1 or gap > cfg.link_gap or (lab_i != lab_j and -1 not in (lab_i, lab_j)):
                    continue
                ratio = max(s_end, s_start) / max(min(s_end, s_start), 1e-6)
                if ratio > 2.0:
                    continue
                pred = end + vel * gap  # constant velocity; the gate grows with the gap
                d = np.linalg.norm(pred - start) / (0.5 * (s_end + s_start))
                if d <= cfg.link_distance + cfg.link_growth * gap:
                    cost[i, j] = d + 0.01 * gap
        if not np.isfinite(cost).any():
            break
        big = 1e6
        matches, _, _ = linear_assignment(np.where(np.isfinite(cost), cost, big), big / 2)
        if not len(matches):
            break
        nxt = {int(i): int(j) for i, j in matches}
        heads = [i for i in nxt if i not in set(nxt.values())]
        absorbed = set()
        for h in heads:  # follow each chain h → j → k ..., in time order by construction
            a, j = tracks[h], nxt[h]
            while True:
                b = tracks[j]
                a.frames += b.frames
                a.boxes += b.boxes
                a.scores += b.scores
                for lab, v in b.label_votes.items():
                    a.label_votes[lab] = a.label_votes.get(lab, 0.0) + v
                absorbed.add(j)
                if j not in nxt:
                    break
                j = nxt[j]
        tracks = [t for k, t in enumerate(tracks) if k not in absorbed]
    return tracks


def extend_tracks(tracks: list[RawTrack], leftovers, cfg: PostConfig) -> list[RawTrack]:
    """Grow each trajectory backwards from its first frame and forwards from its last with the
    detections no track took, along a constant-velocity extrapolation (IoU ≥ ``extend_iou``).
    The online tracker needs a confident detection and a confirmation before a track exists;
    offline, the frames before that are recoverable. Longer tracks choose first."""
    if cfg.extend <= 0 or not leftovers:
        return tracks
    used = [np.zeros(len(lo[1]), bool) for lo in leftovers]
    T = len(leftovers)
    for tr in sorted(tracks, key=lambda t: -len(t.frames)):
        order = np.argsort(tr.frames)
        f = np.asarray(tr.frames)[order]
        b = np.asarray(tr.boxes, np.float64).reshape(-1, 4)[order]
        for direction in (-1, 1):
            k = min(len(f), 8)
            ff, bb = (f[:k], b[:k]) if direction < 0 else (f[-k:], b[-k:])
            edge = ff[0] if direction < 0 else ff[-1]
            c = bb[:, :2] + bb[:, 2:] / 2
            _, vel = _fit(ff, c, edge)
            box = (bb[0] if direction < 0 else bb[-1]).copy()
            t, last, misses, steps = edge, edge, 0, 0
            while misses <= cfg.extend_gap and steps < cfg.extend:
                t += direction
                steps += 1
                if not 0 <= t < T:
                    break
                boxes, scores, labels = leftovers[t]
                free = np.flatnonzero(~used[t])
                if not len(free):
                    misses += 1
                    continue
                pred = box.copy()
                pred[:2] += vel * (t - last)
                iou = iou_one_to_many(pred, boxes[free])
                j = int(np.argmax(iou))
                if iou[j] < cfg.extend_iou:
                    misses += 1
                    continue
                d = free[j]
                used[t][d] = True
                tr.frames.append(int(t))
                tr.boxes.append(boxes[d].copy())
                tr.scores.append(float(scores[d]))
                lab = int(labels[d])
                tr.label_votes[lab] = tr.label_votes.get(lab, 0.0) + float(scores[d])
                box, last, misses = boxes[d].copy(), t, 0
    return tracks


def extrapolate_ends(full: np.ndarray, st: np.ndarray, observed: np.ndarray, steps: int,
                     image_size: tuple[int, int], num_frames: int | None, fit: int = 10,
                     cams: np.ndarray | None = None):
    """Grow a filled trajectory (frames ``full``, states ``st`` = cx, cy, log w, log h, score)
    by up to ``steps`` frames at each end along the line fitted to the observed states of
    its last (first) ``fit`` frames. It stops where the center leaves the image, at frame 0
    and at ``num_frames`` (no forward growth when that is unknown). New frames are not
    observed; they keep the edge score."""
    W, H = image_size
    if steps <= 0 or observed.sum() < 3:
        return full, st, observed
    parts_f, parts_s, parts_o = [full], [st], [observed]
    for direction in (-1, 1):
        idx = np.arange(min(fit, len(full)))
        idx = idx if direction < 0 else len(full) - 1 - idx
        idx = idx[observed[idx]]
        if len(idx) < 3 or (direction > 0 and num_frames is None):
            continue
        edge = full[0] if direction < 0 else full[-1]
        at, vel = _fit(full[idx], st[idx, :4], edge)
        new = []
        for k in range(1, steps + 1):
            t = edge + direction * k
            if t < 0 or (num_frames is not None and t >= num_frames):
                break
            x = at + vel * (t - edge)
            c = x[:2] if cams is None else cams[t, :2, :2] @ x[:2] + cams[t, :2, 2]  # the image's center
            if not (0 <= c[0] < W and 0 <= c[1] < H):
                break
            new.append((t, np.concatenate([x, st[0 if direction < 0 else -1, 4:]])))
        if new:
            f = np.array([t for t, _ in new])
            v = np.stack([x for _, x in new])
            if direction < 0:
                f, v = f[::-1], v[::-1]
            at_end = len(parts_f) if direction > 0 else 0
            parts_f.insert(at_end, f)
            parts_s.insert(at_end, v)
            parts_o.insert(at_end, np.zeros(len(f), bool))
    return np.concatenate(parts_f), np.concatenate(parts_s), np.concatenate(parts_o)


def _as_cams(camera) -> np.ndarray | None:
    """The associator's cumulative camera transforms as one (N, 3, 3) array (None: unknown)."""
    return np.asarray(camera, np.float64) if camera is not None and len(camera) else None


def _camera_states(st: np.ndarray, cams: np.ndarray, inverse: bool) -> np.ndarray:
    """(N, 4) cx, cy, log w, log h with (N, 3, 3) cumulative camera transforms: image → frame-0
    coordinates (``inverse``) or back. Sizes follow the transform's scale (its rotation is
    left out: boxes stay axis-aligned)."""
    A = cams[:, :2, :2]
    scale = np.sqrt(np.abs(np.linalg.det(A)))
    out = st.copy()
    if inverse:
        inv = np.linalg.inv(A)
        out[:, :2] = np.einsum("nij,nj->ni", inv, st[:, :2] - cams[:, :2, 2])
        out[:, 2:4] -= np.log(scale)[:, None]
    else:
        out[:, :2] = np.einsum("nij,nj->ni", A, st[:, :2]) + cams[:, :2, 2]
        out[:, 2:4] += np.log(scale)[:, None]
    return out


def _trajectory(frames, boxes, scores, label, cfg: PostConfig, image_size, num_frames, cams):
    """One track's observed frames → a Trajectory, or why not: "short" or "sparse" (too few of its
    frames observed), "filtered" (score). ``cams``: stabilise with these camera transforms."""
    W, H = image_size
    state = np.concatenate([boxes[:, :2] + boxes[:, 2:] / 2, np.log(boxes[:, 2:]), scores[:, None]], 1)
    if cams is not None:  # gaps and ends follow the world, not the image: the camera moves meanwhile
        state[:, :4] = _camera_states(state[:, :4], cams[frames], inverse=True)
    if cfg.interpolate:
        full, st, observed = _fill(frames, state, cfg.max_gap)
    else:
        full, st, observed = frames, state, np.ones(len(frames), bool)
    inner = (full[0], full[-1])
    full, st, observed = extrapolate_ends(full, st, observed, cfg.extrapolate, image_size, num_frames, cams=cams)
    runs = np.split(np.arange(len(full)), np.flatnonzero(np.diff(full) > 1) + 1)
    for r in runs:  # smooth each contiguous run, never across a hole
        st[r, :4] = gauss_smooth(st[r, :4], cfg.smooth_sigma)
    if cams is not None:
        st[:, :4] = _camera_states(st[:, :4], cams[full], inverse=False)
    w, h = np.exp(st[:, 2]), np.exp(st[:, 3])
    x1, y1 = np.clip(st[:, 0] - w / 2, 0, W), np.clip(st[:, 1] - h / 2, 0, H)
    x2, y2 = np.clip(st[:, 0] + w / 2, 0, W), np.clip(st[:, 1] + h / 2, 0, H)
    bw, bh = x2 - x1, y2 - y1
    area = bw * bh
    with np.errstate(divide="ignore", invalid="ignore"):
        aspect = bw / bh
    good = (bw > 0) & (bh > 0) & (area >= cfg.min_area) & (area <= cfg.max_area_frac * W * H) \
        & (aspect >= cfg.aspect[0]) & (aspect <= cfg.aspect[1])
    # length and observed fraction without the extrapolated ends: they only add to kept tracks
    core = good & (full >= inner[0]) & (full <= inner[1])
    if core.sum() < max(cfg.min_length, 1):
        return "short"
    if not observed[core].any() or observed[core].sum() < cfg.min_observed * core.sum():
        return "sparse"
    sc = st[good, 4]
    if sc[observed[good]].mean() < cfg.min_mean_score:
        return "filtered"
    return Trajectory(0, full[good], np.stack([x1, y1, bw, bh], 1)[good], sc, observed[good], label)


def postprocess(raw: list[RawTrack], image_size: tuple[int, int], cfg: PostConfig | None = None,
                camera=None, leftovers=None, num_frames: int | None = None) -> list[Trajectory]:
    """``image_size`` is (width, height); ``camera`` and ``leftovers`` come from the associator
    (its cumulative camera transforms and the detections no track took); ``num_frames`` bounds
    the extrapolation of trajectory ends (default: the length of ``leftovers`` when given)."""
    cfg = cfg or PostConfig()
    if num_frames is None and leftovers:
        num_frames = len(leftovers)
    out: list[Trajectory] = []
    cams = _as_cams(camera)
    stable = cfg.stabilise and cams is not None
    for tr in extend_tracks(link_tracklets(raw, cfg, cams), leftovers, cfg):
        if not tr.frames:
            continue
        order = np.argsort(tr.frames, kind="stable")
        frames = np.asarray(tr.frames, int)[order]
        boxes = np.asarray(tr.boxes, np.float64).reshape(-1, 4)[order]
        scores = np.asarray(tr.scores, np.float64)[order]
        ok = np.isfinite(boxes).all(1) & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)
        frames, boxes, scores = frames[ok], boxes[ok], scores[ok]
        pieces = [(frames, boxes, scores)] if len(frames) else []
        while pieces:
            f, b, sc = pieces.pop()
            traj = _trajectory(f, b, sc, tr.label, cfg, image_size, num_frames, cams if stable else None)
            if traj == "sparse" and cfg.split_sparse and len(f) > 1:
                # too few detections for its span as a whole (linking chained sparse pieces):
                # split at the longest gap and keep whichever parts are dense enough
                k = int(np.argmax(np.diff(f))) + 1
                pieces += [(f[:k], b[:k], sc[:k]), (f[k:], b[k:], sc[k:])]
            elif isinstance(traj, Trajectory):
                out.append(traj)
    out.sort(key=lambda t: (int(t.frames[0]), -len(t)))
    for i, t in enumerate(out, 1):
        t.track_id = i
    return out


def raw_to_trajectories(raw: list[RawTrack]) -> list[Trajectory]:
    """Raw tracks as trajectories without any processing (ids kept)."""
    out = []
    for tr in raw:
        f = np.asarray(tr.frames, int)
        out.append(Trajectory(tr.track_id, f, np.asarray(tr.boxes, np.float64).reshape(-1, 4),
                              np.asarray(tr.scores, np.float64), np.ones(len(f), bool), tr.label))
    return out


def mot_lines(trajs: list[Trajectory]) -> str:
    """MOTChallenge text: frame (1-based), id, x, y, w, h, score, -1, -1, -1; sorted by frame, id."""
    rows = []
    for t in trajs:
        for f, b, s in zip(t.frames, t.boxes, t.scores):
            rows.append((int(f) + 1, t.track_id, b, float(s)))
    rows.sort(key=lambda r: (r[0], r[1]))
    return "".join(f"{f},{i},{b[0]:.2f},{b[1]:.2f},{b[2]:.2f},{b[3]:.2f},{s:.4f},-1,-1,-1\n" for f, i, b, s in rows)


def read_mot(path) -> dict[int, list[tuple[int, np.ndarray, float]]]:
    """A MOT file → {track id: [(frame 0-based, xywh, score), ...]}."""
    out: dict[int, list] = {}
    for n, line in enumerate(open(path).read().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split(",")
        if len(parts) < 7:
            raise TdaError(f"{path}:{n}: a MOT line needs frame,id,x,y,w,h,score; got {line!r}")
        f, i = int(float(parts[0])), int(float(parts[1]))
        out.setdefault(i, []).append((f - 1, np.array([float(v) for v in parts[2:6]]), float(parts[6])))
    return out
