"""Area-weighted surface sampling of fixed-topology triangle meshes and point-set resampling (App. A).

Everything is batched over B meshes that share one face array (MANO's 778 vertices / 1538 faces, or a robot link's
mesh), runs on the vertices' device, and draws all randomness from an optional ``torch.Generator`` so that a seed
fixes the result.
"""

from __future__ import annotations

import torch

__all__ = ["resample", "sample_surface", "triangle_areas"]


def _check_mesh(vertices: torch.Tensor, faces: torch.Tensor) -> None:
    if not isinstance(vertices, torch.Tensor) or not isinstance(faces, torch.Tensor):
        raise TypeError("vertices and faces must be torch.Tensor")
    if vertices.ndim < 2 or vertices.shape[-1] != 3 or not vertices.is_floating_point():
        raise ValueError(f"vertices must be a float tensor of shape (..., V, 3), got {tuple(vertices.shape)} "
                         f"{vertices.dtype}")
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.is_floating_point() or faces.dtype == torch.bool:
        raise ValueError(f"faces must be an integer tensor of shape (F, 3), got {tuple(faces.shape)} {faces.dtype}")
    if faces.numel() and (int(faces.min()) < 0 or int(faces.max()) >= vertices.shape[-2]):
        raise ValueError(f"faces index vertices outside [0, {vertices.shape[-2]}): "
                         f"range [{int(faces.min())}, {int(faces.max())}]")


def triangle_areas(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Area of every face.

    Args:
        vertices: (..., V, 3) float (typically (B, V, 3)).
        faces: (F, 3) integer vertex indices, shared by the batch.

    Returns:
        (..., F) areas, in the vertices' dtype.
    """
    _check_mesh(vertices, faces)
    faces = faces.to(device=vertices.device, dtype=torch.long)
    v0, v1, v2 = (vertices[..., faces[:, k], :] for k in range(3))
    return 0.5 * torch.linalg.vector_norm(torch.linalg.cross(v1 - v0, v2 - v0, dim=-1), dim=-1)


#: ``sample_surface`` on the CPU runs the compiled kernel (``gala_exp.geometry._kernels.surface_sample``) for
#: float32 / float64 vertices; False runs the torch path there too (the path other devices run; for tests).
_COMPILED = True

#: Meshes per step of ``sample_surface`` on the CPU, either path: keeps every temporary within the caches (a
#: 32-mesh step of a MANO-sized mesh holds ~2 MB) instead of faulting in fresh pages for (B, F, 9) or (B, n, 3)
#: tensors (1.7x the torch path at B = 1000; the compiled one lost 20 us a frame to glibc's mapping and trimming
#: of the whole batch's uniforms). The result does not depend on it.
_CPU_BATCH_CHUNK = 32


def sample_surface(
    vertices: torch.Tensor,
    faces: torch.Tensor,
    n: int,
    generator: torch.Generator | None = None,
    *,
    return_faces: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Sample points uniformly on the surface of B meshes of one topology (App. A-a).

    Each point independently picks a face with probability proportional to its area (inverse-CDF sampling on the
    per-mesh cumulative areas: the distribution of ``torch.multinomial(areas, n, replacement=True)``, computed so
    that the result does not depend on how the batch is split internally), then a point uniformly inside the
    face: with u, v ~ U(0, 1), ``p = (1 - √u) a + √u (1 - v) b + √u v c`` (taking √u makes the density uniform
    over the triangle instead of crowding vertex ``a``).

    On the CPU (float32 / float64 vertices) a compiled kernel does it mesh by mesh in the caches: the cumulative
    areas summed in float64 and searched through a guide table (``_kernels.surface_sample``; the torch path on
    other devices searches float32 sums, so a point whose uniform falls within float32 rounding of a face
    boundary may take the neighbouring face there: about 4 in 10^5, and its √u may differ in the last bit). The
    same uniforms, so the same generator state gives the same clouds up to those; with a graph to build the
    points are recomputed in torch from the kernel's faces and weights (equal values, differentiable).

    Args:
        vertices: (B, V, 3) float.
        faces: (F, 3) integer, shared by the batch.
        n: points per mesh.
        generator: optional ``torch.Generator`` on the vertices' device; one ``torch.rand(B, n, 3)`` draw.
        return_faces: also return the face id of every point.

    Returns:
        points: (B, n, 3) in the vertices' dtype; differentiable with respect to ``vertices`` (the face choice and
            barycentric coordinates are constants). A mesh whose total area is 0 or non-finite (an invalid hand
            stored as all-zero vertices) gives all-zero points (and zero gradient).
        face_ids: (B, n) int64, only if ``return_faces`` (0 for such meshes).
    """
    _check_mesh(vertices, faces)
    if vertices.ndim != 3:
        raise ValueError(f"vertices must have shape (B, V, 3), got {tuple(vertices.shape)}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"n must be a non-negative int, got {n!r}")
    if faces.shape[0] == 0:
        raise ValueError("faces is empty: nothing to sample from")
    B = vertices.shape[0]
    faces = faces.to(device=vertices.device, dtype=torch.long)
    # Probabilities in at least float32 (half-precision cumulative sums would lose small faces).
    prob_dtype = torch.promote_types(vertices.dtype, torch.float32)
    if _COMPILED and vertices.device.type == "cpu" and vertices.dtype == prob_dtype:
        return _sample_compiled(vertices, faces, n, generator, return_faces)
    u = torch.rand(B, n, 3, generator=generator, device=vertices.device, dtype=prob_dtype)
    step = _CPU_BATCH_CHUNK if vertices.device.type == "cpu" else max(B, 1)
    parts = [_sample_chunk(vertices[i : i + step], faces, u[i : i + step]) for i in range(0, B, step)]
    if not parts:
        points = vertices.new_zeros(0, n, 3)
        face_ids = torch.zeros(0, n, dtype=torch.long, device=vertices.device)
    else:
        points = torch.cat([p for p, _ in parts]) if len(parts) > 1 else parts[0][0]
        face_ids = torch.cat([f for _, f in parts]) if len(parts) > 1 else parts[0][1]
    if return_faces:
        return points, face_ids
    return points


def _sample_compiled(vertices: torch.Tensor, faces: torch.Tensor, n: int, generator: torch.Generator | None,
                     return_faces: bool) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """``sample_surface`` by the compiled kernel, ``_CPU_BATCH_CHUNK`` meshes at a time: the uniforms are drawn
    chunk by chunk (the generator's stream is the one ``torch.rand(B, n, 3)`` gives), so no (B, n, 3) temporary
    besides the result; with a graph to build, the points again in torch from the kernel's faces and weights."""
    from gala_exp.geometry._kernels import surface_sample

    B = vertices.shape[0]
    grad = torch.is_grad_enabled() and vertices.requires_grad
    v = vertices.detach().contiguous()
    f = faces.contiguous().numpy()
    points = torch.empty(B, n, 3, dtype=vertices.dtype)
    face_ids = torch.empty((B, n) if (return_faces or grad) else (0, 0), dtype=torch.long)
    w = torch.empty((B, n, 3) if grad else (0, 0, 0), dtype=vertices.dtype)
    valid = torch.empty(B, dtype=torch.bool)
    step = _CPU_BATCH_CHUNK
    for i in range(0, B, step):
        j = min(i + step, B)
        u = torch.rand(j - i, n, 3, generator=generator, dtype=vertices.dtype)
        surface_sample(v[i:j].numpy(), f, u.numpy(), points[i:j].numpy(),
                       face_ids[i:j].numpy() if face_ids.numel() else face_ids.numpy(),
                       w[i:j].numpy() if w.numel() else w.numpy(), valid[i:j].numpy())
    if grad:
        points = _combine(vertices, faces, face_ids, w, valid[:, None])
    return (points, face_ids) if return_faces else points


def _sample_chunk(vertices: torch.Tensor, faces: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``sample_surface`` on (b, V, 3) vertices with pre-drawn uniforms u (b, n, 3) -> ((b, n, 3), (b, n))."""
    b, F = vertices.shape[0], faces.shape[0]
    with torch.no_grad():
        t = torch.index_select(vertices.detach(), 1, faces.reshape(-1)).view(b, F, 3, 3).to(u.dtype)  # corners
        areas = 0.5 * torch.linalg.vector_norm(
            torch.linalg.cross(t[:, :, 1] - t[:, :, 0], t[:, :, 2] - t[:, :, 0], dim=-1), dim=-1
        )
        cdf = areas.cumsum(dim=-1)
        total = cdf[:, -1:]
        ok = torch.isfinite(total) & (total > 0)  # (b, 1)
        # First face whose cumulative area exceeds u * total: zero-area faces are never picked; the clamp only
        # catches u * total rounding up to total.
        face_ids = torch.searchsorted(cdf, u[..., 0] * total, right=True).clamp_max_(F - 1)
        face_ids = torch.where(ok, face_ids, torch.zeros_like(face_ids))
        su = u[..., 1].sqrt()
        w = torch.stack((1.0 - su, su * (1.0 - u[..., 2]), su * u[..., 2]), dim=-1).to(vertices.dtype)
    return _combine(vertices, faces, face_ids, w, ok), face_ids


def _combine(vertices: torch.Tensor, faces: torch.Tensor, face_ids: torch.Tensor, w: torch.Tensor,
             ok: torch.Tensor) -> torch.Tensor:
    """(b, n, 3) points ``w0 a + w1 b + w2 c`` of faces ``face_ids`` (b, n) with weights w (b, n, 3) (w0 = 1 - √u1,
    w1 = √u1 (1 - u2), w2 = √u1 u2), summed left to right as the compiled kernel sums them; zero where ``ok``
    (b, 1) is False. Differentiable in the vertices."""
    b, n = face_ids.shape
    with torch.no_grad():
        corner_ids = faces[face_ids.reshape(-1)]  # (b n, 3) vertex ids
        rows = torch.arange(b, device=vertices.device).repeat_interleave(n)
    a, c, d = (vertices[rows, corner_ids[:, k]].view(b, n, 3) for k in range(3))
    points = w[..., 0:1] * a + w[..., 1:2] * c + w[..., 2:3] * d
    return torch.where(ok[..., None], points, 0.0)


def _farthest_point_indices(points: torch.Tensor, n: int, start: torch.Tensor) -> torch.Tensor:
    """(B, n) indices of greedy farthest point sampling from ``start`` (B,); ties go to the lowest index."""
    B, M, _ = points.shape
    rows = torch.arange(B, device=points.device)
    idx = torch.empty(B, n, dtype=torch.long, device=points.device)
    dist = torch.full((B, M), float("inf"), dtype=points.dtype, device=points.device)
    current = start
    for i in range(n):
        idx[:, i] = current
        d = (points - points[rows, current][:, None, :]).pow(2).sum(dim=-1)
        dist = torch.minimum(dist, d)
        current = dist.argmax(dim=-1)
    return idx


def resample(
    points: torch.Tensor,
    n: int,
    method: str = "random",
    generator: torch.Generator | None = None,
    *,
    return_indices: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Resample B point sets of M points to n points each (App. A-b: "resample ... to N = 1024 points").

    Methods:
        ``"random"``: a uniformly random subset without replacement when M >= n. When M < n every input point is
            kept once and the n - M extra points are drawn with replacement, so that no input point is lost.
        ``"fps"``: greedy farthest point sampling (squared Euclidean distance), started at an index drawn from
            ``generator``, or at index 0 without one. Needs n <= M. O(n M) per set, a Python loop over n.

    Args:
        points: (B, M, 3) float (any last dim works).
        n: points to keep.
        method: ``"random"`` or ``"fps"``.
        generator: optional ``torch.Generator`` on the points' device.
        return_indices: also return the (B, n) int64 indices into M.

    Returns:
        (B, n, D) gathered from ``points`` (differentiable), and the indices if ``return_indices``.
    """
    if not isinstance(points, torch.Tensor) or points.ndim != 3:
        raise ValueError(f"points must be a tensor of shape (B, M, D), got {getattr(points, 'shape', points)!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"n must be a non-negative int, got {n!r}")
    B, M, D = points.shape
    device = points.device
    if M == 0 and n > 0:
        raise ValueError("cannot resample from an empty point set (M = 0)")

    with torch.no_grad():
        if method == "random":
            if M >= n:
                # The n smallest of M uniform keys per row, in key order: a random permutation truncated to n
                # (argsort(keys)[:, :n]) without sorting all M keys (topk is 4-9x faster at M = 4n; same subset,
                # same order up to tied float32 keys, which max-pooled/FPS encoders and Chamfer do not see).
                keys = torch.rand(B, M, generator=generator, device=device)
                idx = keys.topk(n, dim=-1, largest=False, sorted=True).indices
            else:
                extra = torch.randint(0, M, (B, n - M), generator=generator, device=device)
                idx = torch.cat((torch.arange(M, device=device).expand(B, M), extra), dim=1)
                perm = torch.rand(B, n, generator=generator, device=device).argsort(dim=-1)
                idx = torch.gather(idx, 1, perm)
        elif method == "fps":
            if n > M:
                raise ValueError(f"fps cannot pick n={n} distinct points from M={M}; use method='random'")
            if n == 0:
                idx = torch.zeros(B, 0, dtype=torch.long, device=device)
            else:
                if generator is None:
                    start = torch.zeros(B, dtype=torch.long, device=device)
                else:
                    start = torch.randint(0, M, (B,), generator=generator, device=device)
                idx = _farthest_point_indices(points.detach(), n, start)
        else:
            raise ValueError(f"unknown resample method {method!r}; expected 'random' or 'fps'")

    out = torch.gather(points, 1, idx[..., None].expand(-1, -1, D))
    if return_indices:
        return out, idx
    return out
