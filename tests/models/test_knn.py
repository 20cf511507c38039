import pytest
import torch

from coralmeter.models.knn import knn, knn_edge_index
from reference_dgcnn import knn as full_knn


def test_chunked_knn_equals_full_knn():
    torch.manual_seed(0)
    x = torch.rand(2, 300, 5, dtype=torch.float64)
    chunked = knn(x, k=12, chunk_size=37)
    full = full_knn(x.transpose(1, 2), 12)
    assert torch.equal(chunked, full)
    assert torch.equal(chunked[..., 0], torch.arange(300).expand(2, -1))  # each point is its own nearest


def test_knn_between_sets_matches_brute_force():
    torch.manual_seed(1)
    query, database = torch.rand(1, 20, 3), torch.rand(1, 50, 3)
    idx = knn(query, database, k=4, chunk_size=7)
    distance = torch.cdist(query, database)
    assert torch.equal(idx, distance.topk(4, dim=-1, largest=False).indices)


def test_knn_rejects_bad_input():
    with pytest.raises(ValueError, match="neighbours requested from 5 points"):
        knn(torch.rand(1, 5, 3), k=6)
    with pytest.raises(ValueError, match="knn needs"):
        knn(torch.rand(5, 3), k=2)


def test_edge_index_offsets_each_cloud():
    idx = torch.tensor([[[0, 1], [1, 0]], [[0, 1], [1, 0]]])
    edge_index = knn_edge_index(idx)
    assert edge_index.tolist() == [[0, 1, 1, 0, 2, 3, 3, 2], [0, 0, 1, 1, 2, 2, 3, 3]]
