"""TF without tf2: a static tree for the extrinsic, and a time-stamped buffer for poses.

`TfTree` (static and latest transforms) gives the extrinsic T_cam<-laser, a chain through
base_link. `TfBuffer` keeps /tf and /tf_static with their stamps and looks a chain up at a time
(the laser's pose in the map at a scan's stamp). Frames are compared without a leading slash.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

from ..types import Transform

__all__ = ["TfBuffer", "TfTree", "rigid_inverse"]


def rigid_inverse(m: np.ndarray) -> np.ndarray:
    """Inverse of a 4x4 rigid transform (rotation transposed, translation turned back): a
    few microseconds where a general inverse takes tens, on every TF lookup of every scan."""
    out = np.empty((4, 4))
    rt = m[:3, :3].T
    out[:3, :3] = rt
    out[:3, 3] = -(rt @ m[:3, 3])
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


class TfTree:
    """Edges child -> parent. `lookup(target, source)` returns T_target<-source or None."""

    def __init__(self) -> None:
        self._parent: dict[str, Transform] = {}  # child -> Transform(target=parent, source=child)
        self._static: set[str] = set()

    def add(self, tr: Transform, static: bool = False) -> None:
        child = tr.source.lstrip("/")
        if not child or not tr.target:
            return
        if child in self._static and not static:
            return  # a dynamic message must not override a static edge
        self._parent[child] = tr
        if static:
            self._static.add(child)

    def frames(self) -> set[str]:
        out = set(self._parent)
        out.update(t.target.lstrip("/") for t in self._parent.values())
        return out

    def _path_to_root(self, frame: str) -> list[Transform]:
        path, seen = [], {frame}
        while frame in self._parent:
            tr = self._parent[frame]
            path.append(tr)
            frame = tr.target.lstrip("/")
            if frame in seen:  # a cycle in user data: stop rather than loop forever
                break
            seen.add(frame)
        return path

    def lookup(self, target: str, source: str) -> Transform | None:
        target, source = target.lstrip("/"), source.lstrip("/")
        if target == source:
            return Transform.identity(target, source)
        # Breadth-first over the undirected tree; edges are few (a robot has a handful of frames).
        adj: dict[str, list[tuple[str, Transform]]] = {}
        for child, tr in self._parent.items():
            parent = tr.target.lstrip("/")
            adj.setdefault(child, []).append((parent, tr))
            adj.setdefault(parent, []).append((child, tr.inverse()))
        if source not in adj:
            return None
        prev: dict[str, tuple[str, Transform]] = {}
        queue, seen = deque([source]), {source}
        while queue:
            f = queue.popleft()
            if f == target:
                break
            for nxt, tr in adj.get(f, []):
                if nxt not in seen:
                    seen.add(nxt)
                    prev[nxt] = (f, tr)
                    queue.append(nxt)
        if target not in prev:
            return None
        # Compose from source up to target: T_target<-source = T_target<-a ... T_b<-source.
        chain = []
        f = target
        while f != source:
            p, tr = prev[f]
            chain.append(tr)
            f = p
        out = chain[0]
        for tr in chain[1:]:
            out = Transform(out.matrix @ tr.matrix, out.target, tr.source)
        return Transform(out.matrix, target, source)


# --------------------------------------------------------------------------- time-stamped buffer


def _slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (x, y, z, w), shortest path."""
    d = float(q0 @ q1)
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:  # nearly equal: normalised linear interpolation is exact to ~1e-8
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    th = math.acos(d)
    s = math.sin(th)
    return (math.sin((1.0 - u) * th) * q0 + math.sin(u * th) * q1) / s


class _Series:
    """One dynamic edge child -> parent: samples sorted by stamp, bounded in time and count."""

    __slots__ = ("parent", "quat", "stamps", "xyz")

    def __init__(self, parent: str) -> None:
        self.parent = parent
        self.stamps: list[int] = []
        self.xyz: list[np.ndarray] = []
        self.quat: list[np.ndarray] = []

    def add(self, stamp_ns: int, tr: Transform, cache_ns: int, max_samples: int) -> None:
        i = bisect.bisect_right(self.stamps, stamp_ns)
        if i > 0 and self.stamps[i - 1] == stamp_ns:  # a repeated stamp replaces the sample
            i -= 1
            del self.stamps[i], self.xyz[i], self.quat[i]
        self.stamps.insert(i, stamp_ns)
        self.xyz.insert(i, np.array(tr.translation, dtype=np.float64))
        self.quat.insert(i, np.array(tr.quaternion(), dtype=np.float64))
        newest = self.stamps[-1]
        cut = bisect.bisect_left(self.stamps, newest - cache_ns)
        cut = max(cut, len(self.stamps) - max_samples)
        if cut > 0:
            del self.stamps[:cut], self.xyz[:cut], self.quat[:cut]

    def at(self, stamp_ns: int, child: str) -> Transform | None:
        """The edge at `stamp_ns`, interpolated between its samples (None outside them)."""
        st = self.stamps
        if not st or stamp_ns < st[0] or stamp_ns > st[-1]:
            return None
        i = bisect.bisect_left(st, stamp_ns)
        if st[i] == stamp_ns:
            return Transform.from_quat(self.xyz[i], self.quat[i], self.parent, child)
        u = (stamp_ns - st[i - 1]) / (st[i] - st[i - 1])
        xyz = self.xyz[i - 1] + u * (self.xyz[i] - self.xyz[i - 1])
        return Transform.from_quat(xyz, _slerp(self.quat[i - 1], self.quat[i], u), self.parent,
                                   child)

    def before(self, stamp_ns: int) -> int | None:
        """The newest sample stamp strictly before `stamp_ns`."""
        i = bisect.bisect_left(self.stamps, stamp_ns)
        return self.stamps[i - 1] if i > 0 else None


class TfBuffer:
    """/tf_static and /tf: chain lookups between frames at a time.

    Each frame has one parent (the latest message naming it as child wins, as in tf2). Static
    edges hold at every time; a dynamic edge is known from its oldest to its newest sample
    (linear interpolation of the translation, slerp of the rotation) and not outside them:
    lookups never extrapolate (tf2's rule), and a caller that must act before the next sample
    arrives asks :meth:`latest_ns` for the newest time the whole chain is known. Memory is
    bounded: a dynamic edge keeps the last `cache_s` seconds (tf2's default 10 s), at most
    `max_samples` samples. Frames are compared without a leading slash.

    The static edges are also kept as a :class:`TfTree` (:meth:`static_lookup`): the camera's
    extrinsic and the LiDAR's mount are composed as the bag pre-pass composes them, so a
    stream's live extrinsic equals the offline one bit for bit. One stream keeps one buffer.
    """

    def __init__(self, cache_s: float = 10.0, max_samples: int = 10_000) -> None:
        self._static: dict[str, Transform] = {}
        self._tree = TfTree()  # the static edges only
        self._dynamic: dict[str, _Series] = {}
        self._cache_ns = int(cache_s * 1e9)
        self._max = int(max_samples)

    def add(self, tr: Transform, stamp_ns: int = 0, static: bool = False) -> None:
        """One transform of a /tf (`stamp_ns`: its header stamp) or /tf_static message."""
        if static:
            self._tree.add(tr, static=True)
        child, parent = tr.source.lstrip("/"), tr.target.lstrip("/")
        if not child or not parent or child == parent:
            return
        if static:
            self._static[child] = Transform(tr.matrix, parent, child)
            self._dynamic.pop(child, None)
            return
        if child in self._static:
            return  # a dynamic message must not override a static edge
        s = self._dynamic.get(child)
        if s is None or s.parent != parent:
            s = self._dynamic[child] = _Series(parent)
        s.add(int(stamp_ns), tr, self._cache_ns, self._max)

    def static_lookup(self, target: str, source: str) -> Transform | None:
        """T_target<-source through static edges only (the extrinsic, the mount), or None."""
        return self._tree.lookup(target, source)

    def parent(self, frame: str) -> tuple[str, bool] | None:
        """(parent frame, static?) of `frame`, or None for a root / unknown frame."""
        frame = frame.lstrip("/")
        if frame in self._static:
            return self._static[frame].target, True
        if frame in self._dynamic:
            return self._dynamic[frame].parent, False
        return None

    def _up(self, frame: str) -> list[str]:
        path, seen = [frame], {frame}
        while True:
            p = self.parent(path[-1])
            if p is None or p[0] in seen:
                return path
            path.append(p[0])
            seen.add(p[0])

    def _edges(self, target: str, source: str) -> tuple[list[str], list[str]] | None:
        """Frames from source up to the common ancestor, and from target up to it."""
        up_s, up_t = self._up(source), self._up(target)
        common = set(up_t)
        for i, f in enumerate(up_s):
            if f in common:
                return up_s[: i + 1], up_t[: up_t.index(f) + 1]
        return None

    def _edge(self, child: str, stamp_ns: int) -> Transform | None:
        if child in self._static:
            return self._static[child]
        s = self._dynamic.get(child)
        return None if s is None else s.at(stamp_ns, child)

    def _to_ancestor(self, frames: list[str], stamp_ns: int) -> np.ndarray | None:
        """T_ancestor<-frames[0] (frames[-1] is the ancestor), None when an edge is unknown
        then."""
        if len(frames) == 1:
            return np.eye(4)
        m = None
        for child in frames[:-1]:
            e = self._edge(child, stamp_ns)
            if e is None:
                return None
            m = e.matrix if m is None else e.matrix @ m
        return m

    def lookup(self, target: str, source: str, stamp_ns: int) -> Transform | None:
        """T_target<-source at `stamp_ns`, or None (no chain, or a dynamic edge not known
        then)."""
        target, source = target.lstrip("/"), source.lstrip("/")
        if target == source:
            return Transform.identity(target, source)
        e = self._edges(target, source)
        if e is None:
            return None
        up_s, up_t = e
        a = self._to_ancestor(up_s, stamp_ns)   # T_anc<-source
        if a is None:
            return None
        if len(up_t) == 1:                       # the target is the ancestor (map <- laser)
            return Transform(a, target, source)
        b = self._to_ancestor(up_t, stamp_ns)   # T_anc<-target
        if b is None:
            return None
        return Transform(rigid_inverse(b) @ a, target, source)

    def latest_ns(self, target: str, source: str) -> int | None:
        """The newest stamp at which the chain target <- source is known (the oldest of its
        dynamic edges' newest samples); None without a chain or without dynamic edges."""
        e = self._edges(target.lstrip("/"), source.lstrip("/"))
        if e is None:
            return None
        newest = [self._dynamic[c].stamps[-1] for c in e[0][:-1] + e[1][:-1]
                  if c in self._dynamic and self._dynamic[c].stamps]
        if any(c not in self._static and c not in self._dynamic for c in e[0][:-1] + e[1][:-1]):
            return None
        return min(newest) if newest else None

    def sample_before(self, child: str, stamp_ns: int) -> int | None:
        """The newest sample of `child`'s dynamic edge strictly before `stamp_ns`."""
        s = self._dynamic.get(child.lstrip("/"))
        return None if s is None else s.before(stamp_ns)
