"""The 3D panel's scene drawn with matplotlib: the MarkerArrays a bag holds, as the shipped
Foxglove layout shows them on ``world`` (no rclpy; for the docs' picture of the layout,
where the Foxglove app itself cannot run)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

__all__ = ['latest_markers', 'render_scene']

#: visualization_msgs/Marker types drawn (the others are not in the graph's arrays).
_LINE_STRIP, _LINE_LIST, _SPHERE, _CUBE, _SPHERE_LIST, _TRIANGLE_LIST = 4, 5, 2, 1, 7, 11
_DELETE, _DELETEALL = 2, 3


def latest_markers(arrays: Iterable[Any]) -> list[Any]:
    """The markers a 3D panel shows after ``arrays`` (MarkerArray messages in order): the
    latest of each (namespace, id), deleted ones gone."""
    shown: dict[tuple[str, int], Any] = {}
    for array in arrays:
        for marker in array.markers:
            key = (marker.ns, marker.id)
            if marker.action == _DELETEALL:
                shown.clear()
            elif marker.action == _DELETE:
                shown.pop(key, None)
            else:
                shown[key] = marker
    return list(shown.values())


def render_scene(markers: Iterable[Any], out_path: str | Path, title: str = '',
                 dpi: float = 100.0) -> Path:
    """Draw ``markers`` (points in their frame, ``world`` [m]) in 3D into a PNG.

    Lines keep their colour; spheres are dots; a cube is its edges; triangles (the
    workpiece's cut tiles) are filled. Returns the path written.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(8.0, 6.0))
    ax = fig.add_subplot(projection='3d')
    fig.patch.set_facecolor('#1e1e24')
    ax.set_facecolor('#1e1e24')
    for marker in markers:
        pts = [(p.x, p.y, p.z) for p in marker.points]
        c = marker.color
        colour = (c.r, c.g, c.b, max(c.a, 0.2))
        width = max(0.5, marker.scale.x * 150.0)
        if marker.type == _LINE_STRIP and len(pts) >= 2:
            xs, ys, zs = zip(*pts, strict=True)
            ax.plot(xs, ys, zs, color=colour, linewidth=width)
        elif marker.type == _LINE_LIST:
            for a, b in zip(pts[0::2], pts[1::2], strict=True):
                ax.plot(*zip(a, b, strict=True), color=colour, linewidth=width)
        elif marker.type == _SPHERE_LIST and pts:
            ax.scatter(*zip(*pts, strict=True), color=colour, s=30)
        elif marker.type == _SPHERE:
            p = marker.pose.position
            ax.scatter([p.x], [p.y], [p.z], color=colour, s=40)
        elif marker.type == _TRIANGLE_LIST and pts:
            tris = [pts[i:i + 3] for i in range(0, len(pts) - 2, 3)]
            ax.add_collection3d(Poly3DCollection(tris, facecolor=colour, edgecolor='none'))
    ax.set_xlabel('x [m]', color='w')
    ax.set_ylabel('y [m]', color='w')
    ax.set_zlabel('z [m]', color='w')
    ax.tick_params(colors='w')
    ax.view_init(elev=25, azim=-55)
    ax.set_aspect('equal')
    if title:
        ax.set_title(title, color='w')
    out = Path(out_path)
    fig.savefig(out, dpi=dpi, facecolor=fig.get_facecolor())
    plt.close(fig)
    return out
