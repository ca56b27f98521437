"""A minimal TF buffer: static and latest dynamic transforms, chain lookup between frames.

Enough for the extrinsic T_cam<-laser (a chain through base_link) without tf2. Frames are
compared without a leading slash.
"""

from __future__ import annotations

from collections import deque

from ..types import Transform

__all__ = ["TfTree"]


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
