import torch

from hgeo.data import collate
from hgeo.models import GCLConfig
from hgeo.models.gcl import group_lanes
from hgeo.train.lane_groups import WithLaneGroups


class Frames(torch.utils.data.Dataset):
    """Two frames of GT lanes: straight along x, straight along y, and a curve."""

    def __init__(self):
        t = torch.linspace(0, 1, 11)
        along_x = torch.stack([-20 + 40 * t, torch.zeros(11), torch.zeros(11)], -1)
        along_y = torch.stack([torch.full((11,), 5.0), -20 + 40 * t, torch.zeros(11)], -1)
        curve = torch.stack([10 * torch.cos(2 * t), 10 * torch.sin(2 * t), torch.zeros(11)], -1)
        self.lanes = [torch.stack([along_x, along_y, curve, along_x + 3]), torch.stack([along_y])]
        self.loads = 0

    def __len__(self):
        return len(self.lanes)

    def __getitem__(self, i):
        self.loads += 1
        n = len(self.lanes[i])
        return {"images": torch.zeros(6, 3, 4, 8), "intrinsics": torch.eye(3).expand(6, 3, 3),
                "ego_SE3_cam": torch.eye(4).expand(6, 4, 4), "prior_bev": torch.zeros(4, 20, 10),
                "lanes": self.lanes[i], "te_boxes": torch.zeros(0, 4), "te_labels": torch.zeros(0, dtype=torch.int64),
                "topology_ll": torch.zeros(n, n), "topology_lt": torch.zeros(n, 0), "token": ("train", "s", str(i)),
                "image_hw": (8, 16)}


def test_samples_carry_the_groups_of_their_lanes_computed_once(monkeypatch):
    from hgeo.train import lane_groups

    gcl = GCLConfig()
    ds = WithLaneGroups(Frames(), gcl)
    calls = []
    monkeypatch.setattr(lane_groups, "group_lanes", lambda *a: calls.append(1) or group_lanes(*a))
    first = [ds[i]["lane_groups"] for i in range(len(ds))]
    assert first[0].tolist() == [1, 2, 0, 1] and first[1].tolist() == [1]
    first[0][0] = 7  # a sample's groups are its own copy
    again = [ds[i]["lane_groups"] for i in range(len(ds))]
    assert len(calls) == 2 and ds.ds.loads == 4  # grouped once per frame; the frames load as before
    assert again[0].tolist() == [1, 2, 0, 1]
    batch = collate([ds[0], ds[1]])
    expect = torch.stack([group_lanes(batch.lanes[b], batch.lane_valid[b], gcl) for b in range(2)])
    assert torch.equal(batch.lane_groups, expect)  # what the criterion would compute on the padded batch
