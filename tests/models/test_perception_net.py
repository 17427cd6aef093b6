"""PerceptionNet's cloud side: the default preset's groups cover the cloud; the cloud code reaches adaLN."""
import torch

from uniclothdiff.models.networks import PerceptionNet
from uniclothdiff.models.point_encoder import PointCloudEncoder


def _crumpled_sheet(b=2, n=2048, seed=0):
    """A 0.3 m sheet with folds and uneven density, like a fused cloth cloud (B, N, 3)."""
    g = torch.Generator().manual_seed(seed)
    uv = torch.rand(b, n, 2, generator=g) ** 1.5 - 0.5  # denser towards one corner
    z = 0.05 * torch.sin(6 * uv[..., :1]) * torch.cos(4 * uv[..., 1:])
    return torch.cat([0.3 * uv, z], dim=-1)


def test_the_default_presets_groups_cover_every_point_of_a_2048_point_cloud(template):
    enc = PerceptionNet.from_preset("cpu", *template).points
    assert enc.n_groups * enc.group_size >= 2048
    points = _crumpled_sheet()
    _, members, cell = enc.group(points)
    in_group = torch.zeros(points.shape[:2], dtype=torch.bool).scatter_(1, members.flatten(1), True)
    assert not in_group.all()  # KNN groups alone leave points between centres out ...
    assert cell is not None and cell.shape == points.shape[:2]  # ... each of which has its Voronoi group


def test_a_group_token_pools_its_knn_group_and_its_voronoi_cell():
    enc = PointCloudEncoder(n_groups=6, group_size=4, hidden=(8, 16), dim=8, pos_dim=8, cover=True)
    points = _crumpled_sheet(b=2, n=96)
    centre_idx, members, cell = enc.group(points)
    for b in range(2):
        rows = []
        for g in range(6):
            pool = set(members[b, g].tolist()) | set(torch.nonzero(cell[b] == g).flatten().tolist())
            local = points[b, sorted(pool)] - points[b, centre_idx[b, g]]
            rows.append(enc.point_mlp(local).amax(dim=0))
        want = enc.proj(torch.stack(rows)) + enc.pos(points[b, centre_idx[b]])
        assert torch.allclose(enc(points)[b], want, atol=1e-6)


def test_the_cloud_code_alone_changes_the_regression_output_when_the_cloud_changes(template):
    """With every cross-attention output zeroed, the cloud reaches the vertices only through c."""
    net = PerceptionNet.from_preset("tiny", *template)
    points = _crumpled_sheet(b=1, n=256)
    x, t = torch.zeros(1, len(template[0]), 3), torch.zeros(1)
    target = torch.randn(1, len(template[0]), 3, generator=torch.Generator().manual_seed(1))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(5):  # open the adaLN-zero gates and the zero-initialised decoder
        loss = (net(x, t, points) - target).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        for block in net.blocks:
            block.cross.proj.weight.zero_()
            block.cross.proj.bias.zero_()
        turned = points @ torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]).T * 1.5
        assert not torch.allclose(net(x, t, points), net(x, t, turned), atol=1e-6)
        net.cloud_code[-1].weight.zero_()
        net.cloud_code[-1].bias.zero_()
        assert torch.allclose(net(x, t, points), net(x, t, turned), atol=1e-6)  # no other path is left
