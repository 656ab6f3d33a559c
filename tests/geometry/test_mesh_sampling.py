"""Area-weighted surface sampling and resampling, against trimesh, scipy.stats and brute force."""

import numpy as np
import pytest
import torch
import trimesh
from scipy import stats

from gala_exp.geometry.mesh_sampling import resample, sample_surface, triangle_areas


def unequal_triangles(scales=(0.1, 0.5, 1.0, 3.0, 7.0)) -> tuple[torch.Tensor, torch.Tensor]:
    """Disjoint right triangles of very different areas (0.5 s²), at different places; float64."""
    verts, faces = [], []
    for k, s in enumerate(scales):
        o = np.array([10.0 * k, 0.0, 0.0])
        verts += [o, o + (s, 0, 0), o + (0, s, 0.3 * s)]
        faces.append((3 * k, 3 * k + 1, 3 * k + 2))
    return torch.tensor(np.array(verts)), torch.tensor(faces)


def test_triangle_areas_match_trimesh():
    mesh = trimesh.creation.icosphere(subdivisions=2)
    rng = np.random.default_rng(0)
    v = np.stack([mesh.vertices * rng.uniform(0.5, 2.0, 3) for _ in range(3)])
    areas = triangle_areas(torch.tensor(v), torch.tensor(mesh.faces))
    assert areas.shape == (3, len(mesh.faces))
    for b in range(3):
        ref = trimesh.Trimesh(v[b], mesh.faces, process=False).area_faces
        np.testing.assert_allclose(areas[b].numpy(), ref, rtol=1e-12)


@pytest.mark.parametrize("compiled", [True, False])
def test_face_frequencies_proportional_to_area(compiled, monkeypatch):
    import gala_exp.geometry.mesh_sampling as ms

    monkeypatch.setattr(ms, "_COMPILED", compiled)
    v, f = unequal_triangles()
    # Two batch elements with different relative areas: the second stretches the first triangle 40x along x.
    v2 = v.clone()
    v2[1, 0] = 40 * 0.1
    verts = torch.stack((v, v2))
    n = 20000
    _, face_ids = sample_surface(verts, f, n, generator=torch.Generator().manual_seed(0), return_faces=True)
    areas = np.stack([trimesh.Trimesh(verts[b].numpy(), f.numpy(), process=False).area_faces for b in range(2)])
    for b in range(2):
        counts = np.bincount(face_ids[b].numpy(), minlength=len(f))
        expected = n * areas[b] / areas[b].sum()
        assert stats.chisquare(counts, expected).pvalue > 1e-3


def barycentric(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float]:
    """Barycentric coordinates of p's projection on the plane of (a, b, c) and p's distance to that plane."""
    A = np.stack((b - a, c - a), axis=1)  # (3, 2)
    uv, *_ = np.linalg.lstsq(A, p - a, rcond=None)
    dist = np.linalg.norm(a + A @ uv - p)
    return np.array([1 - uv.sum(), uv[0], uv[1]]), dist


def test_points_lie_on_their_faces():
    mesh = trimesh.creation.icosphere(subdivisions=1)
    gen = torch.Generator().manual_seed(1)
    v = torch.tensor(mesh.vertices)[None] * torch.tensor([1.0, 2.0, 0.5], dtype=torch.float64)
    v = v + 0.05 * torch.randn(2, *mesh.vertices.shape, generator=gen, dtype=torch.float64)
    f = torch.tensor(mesh.faces)
    pts, face_ids = sample_surface(v, f, 300, generator=gen, return_faces=True)
    assert pts.shape == (2, 300, 3) and face_ids.shape == (2, 300) and face_ids.dtype == torch.long
    for b in range(2):
        for p, fi in zip(pts[b].numpy(), face_ids[b].numpy()):
            a, bb, c = v[b, f[fi]].numpy()
            w, dist = barycentric(p, a, bb, c)
            assert dist < 1e-9
            assert (w >= -1e-9).all() and (w <= 1 + 1e-9).all()
            assert abs(w.sum() - 1) < 1e-12


def test_uniform_inside_a_triangle():
    # Uniform density: the mean is the centroid, and the medial triangle (a quarter of the area) gets 1/4 of the
    # points. Without the sqrt trick the points crowd the first vertex and both checks fail.
    v = torch.tensor([[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]]], dtype=torch.float64)
    f = torch.tensor([[0, 1, 2]])
    n = 40000
    pts = sample_surface(v, f, n, generator=torch.Generator().manual_seed(2))[0].numpy()
    np.testing.assert_allclose(pts.mean(0), v[0].mean(0).numpy(), atol=0.01)
    # Medial triangle with corners (1,0), (1,0.5), (0,0.5): x/2 + y >= 0.5 and x <= 1 and y <= 0.5.
    inside = (pts[:, 0] / 2 + pts[:, 1] >= 0.5) & (pts[:, 0] <= 1) & (pts[:, 1] <= 0.5)
    k = int(inside.sum())
    assert stats.binomtest(k, n, 0.25).pvalue > 1e-3


def test_seed_determinism():
    v, f = unequal_triangles()
    v = v[None].float()
    a = sample_surface(v, f, 64, generator=torch.Generator().manual_seed(7))
    b = sample_surface(v, f, 64, generator=torch.Generator().manual_seed(7))
    c = sample_surface(v, f, 64, generator=torch.Generator().manual_seed(8))
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)
    assert a.dtype == torch.float32


@pytest.mark.parametrize("compiled", [True, False])
def test_result_does_not_depend_on_internal_batch_chunking(compiled, monkeypatch):
    """Both CPU paths work in chunks of meshes (the compiled one draws its uniforms chunk by chunk): the clouds
    are the same for any chunk size."""
    import gala_exp.geometry.mesh_sampling as ms

    mesh = trimesh.creation.icosphere(subdivisions=1)
    gen = torch.Generator().manual_seed(4)
    v = torch.tensor(mesh.vertices, dtype=torch.float32) + 0.05 * torch.randn(70, len(mesh.vertices), 3, generator=gen)
    f = torch.tensor(mesh.faces)
    monkeypatch.setattr(ms, "_COMPILED", compiled)
    ref, ref_faces = sample_surface(v, f, 50, generator=torch.Generator().manual_seed(0), return_faces=True)
    for chunk in (1, 7, 1000):
        monkeypatch.setattr(ms, "_CPU_BATCH_CHUNK", chunk)
        out, faces = sample_surface(v, f, 50, generator=torch.Generator().manual_seed(0), return_faces=True)
        assert torch.equal(out, ref) and torch.equal(faces, ref_faces)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_compiled_sampler_is_the_inverse_cdf_and_agrees_with_the_torch_path(seed, dtype, monkeypatch):
    """The CPU kernel picks, for every point, the face a float64 binary search of the cumulative areas picks
    (numpy's searchsorted, brute force per mesh), never a zero-area face, and puts the point at the barycentric
    combination of that face's corners; the torch path (other devices') picks the same faces but where float32
    sums round across a boundary; with a graph the points and faces are the no-graph ones."""
    import gala_exp.geometry.mesh_sampling as ms

    mesh = trimesh.creation.icosphere(subdivisions=2)
    gen = torch.Generator().manual_seed(seed)
    B, n = 40, 300
    v = (torch.tensor(mesh.vertices) + 0.2 * torch.randn(B, len(mesh.vertices), 3, generator=gen)).to(dtype)
    faces = np.asarray(mesh.faces).copy()
    faces[::17, 2] = faces[::17, 1]  # zero-area faces among the others
    f = torch.tensor(faces)
    pts, fid = sample_surface(v, f, n, generator=torch.Generator().manual_seed(seed), return_faces=True)
    u = torch.rand(B, n, 3, generator=torch.Generator().manual_seed(seed), dtype=dtype).double().numpy()
    tri = v.double().numpy()[:, faces]  # (B, F, 3, 3)
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0]), axis=-1)
    cdf = areas.cumsum(-1)
    want = np.stack([np.searchsorted(cdf[b], u[b, :, 0] * cdf[b, -1], side="right") for b in range(B)])
    np.testing.assert_array_equal(fid.numpy(), np.minimum(want, len(faces) - 1))
    assert (areas[np.arange(B)[:, None], fid.numpy()] > 0).all()
    su = np.sqrt(u[..., 1])
    w = np.stack((1 - su, su * (1 - u[..., 2]), su * u[..., 2]), -1)
    corners = tri[np.arange(B)[:, None], fid.numpy()]  # (B, n, 3 corners, 3)
    tol = 1e-6 if dtype == torch.float32 else 1e-12
    np.testing.assert_allclose(pts.double().numpy(), np.einsum("bnc,bncx->bnx", w, corners), rtol=0, atol=tol)
    vg = v.clone().requires_grad_(True)
    pg, fg = sample_surface(vg, f, n, generator=torch.Generator().manual_seed(seed), return_faces=True)
    assert torch.equal(fg, fid)
    torch.testing.assert_close(pg.detach(), pts, rtol=0, atol=tol)
    monkeypatch.setattr(ms, "_COMPILED", False)
    pt, ft = sample_surface(v, f, n, generator=torch.Generator().manual_seed(seed), return_faces=True)
    same = ft == fid
    assert same.float().mean() > 0.999
    torch.testing.assert_close(pt[same], pts[same], rtol=0, atol=tol)


@pytest.mark.parametrize("compiled", [True, False])
def test_zero_area_and_nonfinite_batch_elements_give_zeros(compiled, monkeypatch):
    import gala_exp.geometry.mesh_sampling as ms

    monkeypatch.setattr(ms, "_COMPILED", compiled)
    mesh = trimesh.creation.icosphere(subdivisions=1)
    v = torch.tensor(mesh.vertices, dtype=torch.float32)[None].repeat(3, 1, 1)
    v[1] = 0.0  # an invalid hand stored as zeros
    v[2, 5, 1] = float("nan")
    v.requires_grad_(True)
    pts = sample_surface(v, torch.tensor(mesh.faces), 128, generator=torch.Generator().manual_seed(0))
    assert torch.isfinite(pts).all()
    assert (pts[1:] == 0).all()
    assert (pts[0].norm(dim=-1) > 0.5).all()  # the valid sphere is sampled on its surface
    pts.sum().backward()
    assert torch.isfinite(v.grad).all() and (v.grad[1:] == 0).all()


def test_gradient_flows_to_vertices():
    v, f = unequal_triangles((1.0,))
    v = v[None].requires_grad_(True)
    pts = sample_surface(v, f, 10, generator=torch.Generator().manual_seed(0))
    pts[..., 0].sum().backward()
    # Each point is a convex combination of its face's corners: d(sum of x)/d(x of the corners) totals n.
    assert v.grad[..., 0].sum().item() == pytest.approx(10.0)


def test_sample_surface_bad_input():
    v, f = unequal_triangles()
    with pytest.raises(ValueError, match="outside"):
        sample_surface(v[None], f + 100, 10)
    with pytest.raises(ValueError, match="integer"):
        sample_surface(v[None], f.double(), 10)
    with pytest.raises(ValueError, match=r"\(B, V, 3\)"):
        sample_surface(v, f, 10)


# --- resample ---------------------------------------------------------------------------------------------------


def fps_reference(points: np.ndarray, n: int, start: int) -> list[int]:
    """Farthest point sampling with explicit loops (squared distances; first index wins ties)."""
    chosen = [start]
    for _ in range(n - 1):
        best, best_d = -1, -1.0
        for i in range(len(points)):
            d = min(float(np.sum((points[i] - points[j]) ** 2)) for j in chosen)
            if d > best_d:
                best, best_d = i, d
        chosen.append(best)
    return chosen


def test_fps_known_configuration():
    # A cluster near the origin plus four far corners: from index 0 FPS must pick the corners in order of distance.
    gen = torch.Generator().manual_seed(0)
    cluster = 0.01 * torch.randn(20, 3, generator=gen, dtype=torch.float64)
    corners = torch.tensor([[5.0, 0, 0], [0, -4.0, 0], [-5.0, -4.0, 0], [0, 0, 3.0]], dtype=torch.float64)
    pts = torch.cat((cluster, corners))[None]
    _, idx = resample(pts, 5, "fps", return_indices=True)
    # Squared distances from the start (origin): [20] 25, [21] 16, [22] 41, [23] 9 -> pick 22.
    # Min over {0, 22}: [20] min(25, 116) = 25, [21] min(16, 25) = 16, [23] min(9, 50) = 9 -> pick 20.
    # Min over {0, 22, 20}: [21] 16, [23] 9 -> pick 21, then 23; the cluster points stay ~1e-4 away.
    assert idx[0].tolist() == [0, 22, 20, 21, 23]


def test_fps_matches_bruteforce_and_is_subset():
    gen = torch.Generator().manual_seed(3)
    pts = torch.randn(3, 60, 3, generator=gen, dtype=torch.float64)
    out, idx = resample(pts, 12, "fps", generator=torch.Generator().manual_seed(5), return_indices=True)
    start = torch.randint(0, 60, (3,), generator=torch.Generator().manual_seed(5))
    for b in range(3):
        assert idx[b].tolist() == fps_reference(pts[b].numpy(), 12, int(start[b]))
        assert len(set(idx[b].tolist())) == 12
        # Every output point is one of the input points.
        assert (out[b][:, None] == pts[b][None]).all(dim=-1).any(dim=-1).all()


def test_random_resample_without_and_with_replacement():
    gen = torch.Generator().manual_seed(0)
    pts = torch.randn(4, 50, 3, generator=gen)
    out, idx = resample(pts, 30, "random", generator=gen, return_indices=True)
    assert out.shape == (4, 30, 3)
    for b in range(4):
        assert len(set(idx[b].tolist())) == 30  # without replacement
        torch.testing.assert_close(out[b], pts[b, idx[b]])
    up, idx = resample(pts, 120, "random", generator=gen, return_indices=True)
    assert up.shape == (4, 120, 3)
    for b in range(4):
        assert set(idx[b].tolist()) == set(range(50))  # M < n: nothing lost, the rest repeats
    # Seeded: reproducible.
    a = resample(pts, 30, generator=torch.Generator().manual_seed(9))
    assert torch.equal(a, resample(pts, 30, generator=torch.Generator().manual_seed(9)))


def test_random_resample_is_a_truncated_random_permutation():
    """The subset equals the brute-force argsort of the same keys (a random permutation truncated to n), and every
    point is kept with probability n / M (a binomial 5-sigma band over 4,000 draws)."""
    pts = torch.randn(4000, 64, 3)
    gen = torch.Generator().manual_seed(3)
    _, idx = resample(pts, 16, "random", generator=gen, return_indices=True)
    keys = torch.rand(4000, 64, generator=torch.Generator().manual_seed(3))
    brute = keys.argsort(dim=-1)[:, :16]
    assert torch.equal(idx.sort(dim=-1).values, brute.sort(dim=-1).values)
    # Same order too, wherever the row has no tied keys (ties among 64 float32 keys are rare).
    untied = torch.tensor([len(set(k.tolist())) == 64 for k in keys])
    assert untied.float().mean() > 0.99
    assert torch.equal(idx[untied], brute[untied])
    counts = torch.bincount(idx.flatten(), minlength=64).double()
    p, n = 16 / 64, 4000
    assert (counts - n * p).abs().max() < 5 * (n * p * (1 - p)) ** 0.5


def test_resample_errors():
    pts = torch.randn(2, 10, 3)
    with pytest.raises(ValueError, match="unknown resample method"):
        resample(pts, 5, "poisson")
    with pytest.raises(ValueError, match="fps"):
        resample(pts, 11, "fps")
    with pytest.raises(ValueError, match="empty"):
        resample(torch.zeros(2, 0, 3), 5)
