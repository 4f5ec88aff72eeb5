"""Write torch_reference.npz: a small network's weights, inputs and PyTorch's outputs.

tests/test_learned.py checks that vlmnav's numpy network gives PyTorch's outputs for
the same weights, without PyTorch installed. Run it again (with PyTorch) only when the
layer types change:

    python tests/data/make_torch_reference.py
"""

from pathlib import Path

import numpy as np

LAYERS = {
    "local": [["patch", 3, 4], ["relu"], ["conv", 4, 5], ["relu"], ["pool"], ["conv", 5, 6], ["relu"], ["pool"]],
    "wide": [["patch", 3, 4], ["relu"], ["conv", 4, 3], ["relu"], ["pool"]],
    "head": [["linear", 6 * 2 * 2 + 3 * 2 * 2 + 12, 7], ["relu"], ["linear", 7, 3]],
}


def main() -> None:
    import torch  # here, so that the test can import LAYERS without PyTorch

    from vlmnav.training.fit import torch_network

    torch.manual_seed(0)
    net = torch_network(LAYERS)
    for p in net.parameters():  # biases too, so that they are tested
        torch.nn.init.normal_(p, std=0.5)
    rng = np.random.default_rng(0)
    local = rng.random((5, 3, 16, 16), dtype=np.float32)
    wide = rng.random((5, 3, 8, 8), dtype=np.float32)
    scalars = rng.standard_normal((5, 12)).astype(np.float32)
    with torch.no_grad():
        out = net(torch.from_numpy(local), torch.from_numpy(wide), torch.from_numpy(scalars)).numpy()
    weights = {k: v.numpy() for k, v in net.state_dict().items()}
    np.savez_compressed(
        Path(__file__).with_name("torch_reference.npz"),
        local=local, wide=wide, scalars=scalars, out=out, **{f"w:{k}": v for k, v in weights.items()},
    )


if __name__ == "__main__":
    main()
