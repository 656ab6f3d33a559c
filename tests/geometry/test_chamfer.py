"""Chunked, masked Chamfer distance against brute-force references."""

import numpy as np
import pytest
import torch
from scipy.spatial.distance import cdist

from gala_exp.geometry.chamfer import chamfer_distance, nearest_neighbors


def chamfer_reference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(B,) sum of the two directional means of squared nearest-neighbour distances, full matrices, float64."""
    out = []
    for x, y in zip(a, b):
        d = cdist(x, y, "sqeuclidean")
        out.append(d.min(axis=1).mean() + d.min(axis=0).mean())
    return np.array(out)


def dense_torch_reference(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B,) the same with autograd through a full (B, N, M) matrix of squared differences."""
    d = (a[:, :, None, :] - b[:, None, :, :]).pow(2).sum(-1)
    return d.min(dim=2).values.mean(dim=1) + d.min(dim=1).values.mean(dim=1)


@pytest.fixture
def clouds():
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(5, 37, 3, generator=gen, dtype=torch.float64)
    b = torch.randn(5, 53, 3, generator=gen, dtype=torch.float64) * 1.5 + 0.2
    return a, b


def test_matches_bruteforce(clouds):
    a, b = clouds
    ref = chamfer_reference(a.numpy(), b.numpy())
    per = chamfer_distance(a, b, reduction="none", chunk_size=8)
    np.testing.assert_allclose(per.numpy(), ref, rtol=1e-12)
    np.testing.assert_allclose(chamfer_distance(a, b).item(), ref.mean(), rtol=1e-12)
    np.testing.assert_allclose(chamfer_distance(a, b, reduction="sum").item(), ref.sum(), rtol=1e-12)
    # Asymmetric sizes, swapped arguments: the distance is symmetric.
    np.testing.assert_allclose(chamfer_distance(b, a, reduction="none").numpy(), ref, rtol=1e-12)


def test_float32_far_from_origin():
    # The search subtracts a common centre, so clouds 100 units away keep their neighbours in float32.
    gen = torch.Generator().manual_seed(1)
    a = torch.randn(2, 200, 3, generator=gen, dtype=torch.float64) * 0.05 + 100.0
    b = torch.randn(2, 300, 3, generator=gen, dtype=torch.float64) * 0.05 + 100.0
    ref = chamfer_reference(a.numpy(), b.numpy())
    np.testing.assert_allclose(chamfer_distance(a.float(), b.float(), reduction="none").numpy(), ref, rtol=1e-3)


def test_gradient_matches_dense_autograd(clouds):
    a, b = (x.clone().requires_grad_(True) for x in clouds)
    chamfer_distance(a, b, chunk_size=5).backward()
    ga, gb = a.grad.clone(), b.grad.clone()
    a.grad = b.grad = None
    dense_torch_reference(a, b).mean().backward()
    torch.testing.assert_close(ga, a.grad, atol=1e-14, rtol=1e-12)
    torch.testing.assert_close(gb, b.grad, atol=1e-14, rtol=1e-12)


def test_gradcheck():
    gen = torch.Generator().manual_seed(2)
    a = torch.randn(2, 6, 3, generator=gen, dtype=torch.float64, requires_grad=True)
    b = torch.randn(2, 9, 3, generator=gen, dtype=torch.float64, requires_grad=True)
    mask = torch.tensor([True, True])
    assert torch.autograd.gradcheck(lambda x, y: chamfer_distance(x, y, mask, chunk_size=4), (a, b))
    assert torch.autograd.gradcheck(lambda x, y: chamfer_distance(x, y, reduction="none", chunk_size=2), (a, b))


def test_mask_excludes_value_and_gradient(clouds):
    a, b = (x.clone() for x in clouds)
    mask = torch.tensor([True, False, True, False, True])
    a[1] = float("nan")  # masked entries are never read
    b[3, 4] = float("inf")
    a.requires_grad_(True)
    b.requires_grad_(True)
    loss = chamfer_distance(a, b, mask, chunk_size=16)
    ref = chamfer_reference(clouds[0][mask].numpy(), clouds[1][mask].numpy())
    np.testing.assert_allclose(loss.item(), ref.mean(), rtol=1e-12)
    loss.backward()
    assert (a.grad[~mask] == 0).all() and (b.grad[~mask] == 0).all()
    assert torch.isfinite(a.grad).all() and torch.isfinite(b.grad).all()
    assert (a.grad[mask].abs().sum(dim=(1, 2)) > 0).all()
    per = chamfer_distance(a, b, mask, reduction="none")
    assert torch.isfinite(per).all() and (per[~mask] == 0).all()
    np.testing.assert_allclose(per[mask].detach().numpy(), ref, rtol=1e-12)


def test_no_valid_entry_gives_connected_zero(clouds):
    a, b = (x.clone().requires_grad_(True) for x in clouds)
    mask = torch.zeros(5, dtype=torch.bool)
    for reduction in ("mean", "sum", "none"):
        loss = chamfer_distance(a, b, mask, reduction=reduction)
        assert loss.requires_grad and (loss == 0).all()
        loss.sum().backward()
        assert (a.grad == 0).all() and (b.grad == 0).all()


def test_chunk_size_does_not_change_the_result(clouds):
    a, b = clouds
    outs = [chamfer_distance(a, b, reduction="none", chunk_size=c) for c in (1, 3, 37, 256)]
    for o in outs[1:]:
        assert torch.equal(o, outs[0])
    nn = [nearest_neighbors(a, b, c) for c in (1, 7, 100)]
    for ab, ba in nn[1:]:
        assert torch.equal(ab, nn[0][0]) and torch.equal(ba, nn[0][1])


def test_cpu_batch_split_does_not_change_the_result(clouds, monkeypatch):
    import gala_exp.geometry.chamfer as ch

    a, b = clouds
    ref = chamfer_distance(a, b, reduction="none", chunk_size=8)
    for elements in (1, 100, 10**9):  # one sample per block .. the whole batch per block
        monkeypatch.setattr(ch, "_CPU_BLOCK_ELEMENTS", elements)
        assert torch.equal(chamfer_distance(a, b, reduction="none", chunk_size=8), ref)


def test_nearest_neighbors_against_argmin(clouds):
    a, b = clouds
    nn_ab, nn_ba = nearest_neighbors(a, b, chunk_size=10)
    for k in range(a.shape[0]):
        d = cdist(a[k].numpy(), b[k].numpy(), "sqeuclidean")
        np.testing.assert_array_equal(nn_ab[k].numpy(), d.argmin(axis=1))
        np.testing.assert_array_equal(nn_ba[k].numpy(), d.argmin(axis=0))


def test_identical_clouds_have_zero_distance():
    a = torch.randn(3, 20, 3)
    assert torch.equal(chamfer_distance(a, a.clone(), reduction="none"), torch.zeros(3))


@pytest.mark.parametrize(
    "a_shape, b_shape, kwargs, match",
    [
        ((2, 5, 3), (3, 5, 3), {}, "batch"),
        ((2, 5, 3), (2, 5, 2), {}, "point dimension"),
        ((2, 5), (2, 5, 3), {}, r"\(B, N, D\)"),
        ((2, 0, 3), (2, 5, 3), {}, "at least one point"),
        ((2, 5, 3), (2, 5, 3), {"reduction": "max"}, "reduction"),
        ((2, 5, 3), (2, 5, 3), {"chunk_size": 0}, "chunk_size"),
        ((2, 5, 3), (2, 5, 3), {"mask": torch.ones(3, dtype=torch.bool)}, "mask"),
        ((2, 5, 3), (2, 5, 3), {"mask": torch.ones(2)}, "mask"),
    ],
)
def test_bad_input_raises(a_shape, b_shape, kwargs, match):
    with pytest.raises(ValueError, match=match):
        chamfer_distance(torch.zeros(a_shape), torch.zeros(b_shape), **kwargs)
