"""Loads steerlab's exported weights into PyTorch with load_state_dict(strict=True) and checks
that PyTorch gives the same outputs (see examples/export_for_pytorch.rs). Needs only torch:
the safetensors files are parsed here and the ResNet-18 is torchvision's layout written out.
"""
import json
import struct
import sys

import torch
from torch import nn

DTYPES = {"F32": torch.float32, "I64": torch.int64, "U8": torch.uint8}


def load(path):
    with open(path, "rb") as f:
        data = f.read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    header.pop("__metadata__", None)
    out = {}
    for name, info in header.items():
        b, e = info["data_offsets"]
        buf = bytearray(data[8 + n + b : 8 + n + e])
        t = torch.frombuffer(buf, dtype=DTYPES[info["dtype"]]) if buf else torch.empty(0, dtype=DTYPES[info["dtype"]])
        out[name] = t.reshape(info["shape"]).clone()
    return out


class PilotNet(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 24, 5, stride=2)
        self.conv2 = nn.Conv2d(24, 36, 5, stride=2)
        self.conv3 = nn.Conv2d(36, 48, 5, stride=2)
        self.conv4 = nn.Conv2d(48, 64, 3)
        self.conv5 = nn.Conv2d(64, 64, 3)
        self.fc1 = nn.Linear(1152, 100)
        self.fc2 = nn.Linear(100, 50)
        self.fc3 = nn.Linear(50, 10)
        self.fc4 = nn.Linear(10, 1)

    def forward(self, x):
        for c in [self.conv1, self.conv2, self.conv3, self.conv4, self.conv5]:
            x = nn.functional.elu(c(x))
        x = x.flatten(1)
        for f in [self.fc1, self.fc2, self.fc3]:
            x = nn.functional.elu(f(x))
        return self.fc4(x)


class BasicBlock(nn.Module):  # torchvision.models.resnet.BasicBlock
    def __init__(self, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x):
        y = self.bn2(self.conv2(torch.relu(self.bn1(self.conv1(x)))))
        return torch.relu(y + (x if self.downsample is None else self.downsample(x)))


class ResNet18(nn.Module):  # torchvision.models.resnet18(num_classes=1)
    def __init__(self):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        chans = [(64, 64, 1), (64, 128, 2), (128, 256, 2), (256, 512, 2)]
        for i, (cin, cout, s) in enumerate(chans):
            setattr(self, f"layer{i + 1}", nn.Sequential(BasicBlock(cin, cout, s), BasicBlock(cout, cout, 1)))
        self.fc = nn.Linear(512, 1)

    def forward(self, x):
        x = self.maxpool(torch.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return self.fc(torch.flatten(nn.functional.adaptive_avg_pool2d(x, 1), 1))


def main(d):
    for arch, net in [("pilotnet", PilotNet()), ("resnet18", ResNet18())]:
        net.load_state_dict(load(f"{d}/{arch}.safetensors"), strict=True)
        net.eval()
        io = load(f"{d}/{arch}-io.safetensors")
        x = io["input_u8"].float() / 127.5 - 1.0
        with torch.no_grad():
            y = net(x)
        diff = (y - io["output"]).abs().max().item()
        print(f"{arch}: strict load ok, max |pytorch - steerlab| = {diff:.3g}")
        assert diff < 1e-4, diff


if __name__ == "__main__":
    main(sys.argv[1])
