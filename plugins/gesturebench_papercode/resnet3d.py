"""The 3D-ResNet-50 of Hara et al. (2018), as the paper's ``3DCNN_Resnet/resnet.py`` builds it.

Written here from the architecture, with that file's module names (``conv1``, ``bn1``,
``layer1``..``layer4`` of bottleneck blocks ``conv1/bn1/conv2/bn2/conv3/bn3`` plus
``downsample.0/1``, ``fc``) so that a checkpoint the code saved loads:

- stem: a 7x7x7 convolution, stride (1, 2, 2), 64 channels, batch norm, ReLU, then a 3x3x3
  max-pool of stride 2 (time included);
- stages of 3, 4, 6, 3 bottlenecks (1x1x1, 3x3x3, 1x1x1, expansion 4) on 64, 128, 256, 512
  channels; stages 2-4 stride 2 in their 3x3x3 convolution; projection shortcuts (type "B": a
  strided 1x1x1 convolution and batch norm) wherever the shape changes;
- global average pooling to the 2048-D embedding, and ``fc`` to ``num_classes`` (16 in the
  code: 15 gestures and background);
- Kaiming-normal (fan-out) convolutions, batch norms at weight 1 and bias 0: no pretraining.

``width`` and ``layers`` shrink it for the tiny preset (1/8 width, one block per stage).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

PLANES = (64, 128, 256, 512)
LAYERS_50 = (3, 4, 6, 3)
EXPANSION = 4
CODE_CLASSES = 16  #: ``resnet.py``'s default: 15 JIGSAWS gestures and the background


class Bottleneck(nn.Module):
    def __init__(self, cin: int, planes: int, stride: int = 1) -> None:
        super().__init__()
        cout = planes * EXPANSION
        self.conv1 = nn.Conv3d(cin, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm3d(planes)
        self.conv2 = nn.Conv3d(planes, planes, 3, stride=stride, padding=1, bias=False)
        self.bn2 = nn.BatchNorm3d(planes)
        self.conv3 = nn.Conv3d(planes, cout, 1, bias=False)
        self.bn3 = nn.BatchNorm3d(cout)
        self.relu = nn.ReLU(inplace=True)
        self.downsample: nn.Module | None = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(nn.Conv3d(cin, cout, 1, stride=stride, bias=False),
                                            nn.BatchNorm3d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        shortcut = x if self.downsample is None else self.downsample(x)
        return self.relu(out + shortcut)


class ResNet3d(nn.Module):
    """Backbone plus ``fc``; :meth:`features` is the pooled embedding."""

    def __init__(self, num_classes: int = CODE_CLASSES, *, width: float = 1.0,
                 layers: Sequence[int] = LAYERS_50) -> None:
        super().__init__()
        planes = [max(1, round(p * width)) for p in PLANES]
        self.conv1 = nn.Conv3d(3, planes[0], (7, 7, 7), stride=(1, 2, 2), padding=(3, 3, 3),
                               bias=False)
        self.bn1 = nn.BatchNorm3d(planes[0])
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool3d(3, stride=2, padding=1)
        cin = planes[0]
        for i, (p, n) in enumerate(zip(planes, layers, strict=True)):
            blocks = []
            for j in range(n):
                blocks.append(Bottleneck(cin, p, stride=2 if (i > 0 and j == 0) else 1))
                cin = p * EXPANSION
            self.add_module(f"layer{i + 1}", nn.Sequential(*blocks))
        self.feature_dim = cin
        self.fc = nn.Linear(cin, num_classes)
        for m in self.modules():
            if isinstance(m, nn.Conv3d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm3d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    @property
    def num_classes(self) -> int:
        return int(self.fc.out_features)

    def replace_fc(self, num_classes: int) -> None:
        """A new, randomly initialised classifier with ``num_classes`` outputs."""
        self.fc = nn.Linear(self.feature_dim, num_classes).to(self.fc.weight.device)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, 3, T, H, W)`` -> ``(N, feature_dim)`` (2048 for the full model)."""
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        for i in range(1, 5):
            x = getattr(self, f"layer{i}")(x)
        return x.mean(dim=(2, 3, 4))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.features(x))
