"""The peer side of bench/compare: the same workloads as crates/bench/src/workloads.rs, written
as a careful PyTorch + Captum + OpenCV user would write them, on the same inputs (the fixture
files written by `steerlab-bench fixtures`).

Choices that make the two sides compute the same thing (read from steerlab's code):

- PilotNet: conv1..conv5 (24/36/48 @5x5 stride 2, 64/64 @3x3 stride 1, valid), fc 1152-100-50-10-1,
  ELU after every layer but the last (crates/nn/src/model/pilotnet.rs); ResNet-18:
  torchvision resnet18(num_classes=1) (crates/nn/src/model/resnet.rs). Inputs x/127.5 - 1 of the
  planar u8 YUV frames; targets steering_deg / 10 (target_scale_deg).
- Adam lr 1e-4, betas (0.9, 0.999), eps 1e-8, and Keras-style L2 1e-3 on conv/linear weights only
  (`*.weight` with >= 2 dims): torch.optim.Adam's coupled weight_decay = 2*lambda on that
  parameter group adds 2*lambda*w to the gradient before the update, which is what
  crates/nn/src/optim.rs does.
- Memory format: channels-last (NHWC) model and inputs, as steerlab runs them
  (crates/nn/src/model/mod.rs `channels_last`): like for like, same oneDNN kernels. The
  `pilotnet_train_nchw` workload times PyTorch's default NCHW format, what most PyTorch code
  runs, against the same steerlab step.
- Integrated Gradients: Captum IntegratedGradients(n_steps=50, method="gausslegendre") of the
  steering output in degrees, black baseline = model input of an all-black RGB frame,
  YUV (0, 128, 128) -> (-1, 128/127.5 - 1, 128/127.5 - 1) (crates/nn/src/saliency/baseline.rs).
- Canny: cv2.GaussianBlur((7, 7), 1.4, BORDER_REPLICATE) + cv2.Canny(15, 40, L2gradient=True):
  imageproc's 7-tap sigma=1.4 blur and steerlab's default thresholds (crates/lanes/src/canny.rs).
- prepare: cv2.imdecode, rows 400: (crop of a 1200-row frame), cv2.resize(200x66, INTER_AREA),
  cv2.cvtColor(BGR2YCrCb) and the planes reordered Y, Cb, Cr = steerlab's Y, U, V
  (crates/data/src/color.rs: full-range BT.601, the JFIF YCbCr).
"""

import concurrent.futures as cf
import json
import os

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

FRAME_SHAPE = (3, 66, 200)
TARGET_SCALE = 10.0
L2 = 1e-3
LR = 1e-4


class PilotNet(nn.Module):
    """NVIDIA's PilotNet with steerlab's names and layout (loads its export strictly)."""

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
        for c in (self.conv1, self.conv2, self.conv3, self.conv4, self.conv5):
            x = F.elu(c(x))
        x = x.flatten(1)
        x = F.elu(self.fc1(x))
        x = F.elu(self.fc2(x))
        x = F.elu(self.fc3(x))
        return self.fc4(x)


def make_model(arch):
    if arch == "pilotnet":
        return PilotNet()
    import torchvision

    return torchvision.models.resnet18(num_classes=1)


def load_model(arch, path, nchw=False):
    """The model with the weights of a steerlab export (safetensors), strict; channels-last
    unless `nchw`."""
    from safetensors.torch import load_file

    model = make_model(arch)
    model.load_state_dict(load_file(path), strict=True)
    return model if nchw else model.to(memory_format=torch.channels_last)


def channels_last(xs):
    return xs.contiguous(memory_format=torch.channels_last)


def adam(model):
    """Adam with Keras-style L2 on conv/linear weights (coupled weight decay 2*lambda)."""
    reg, rest = [], []
    for name, p in model.named_parameters():
        (reg if name.endswith("weight") and p.dim() >= 2 else rest).append(p)
    return torch.optim.Adam(
        [{"params": reg, "weight_decay": 2 * L2}, {"params": rest, "weight_decay": 0.0}],
        lr=LR, betas=(0.9, 0.999), eps=1e-8,
    )


def normalize(u8):
    return u8.float().div_(127.5).sub_(1.0)


def black_baseline(xs):
    c = 128 / 127.5 - 1
    return torch.tensor([-1.0, c, c], dtype=xs.dtype, device=xs.device).view(1, 3, 1, 1) \
        .expand_as(xs).contiguous()


class Fixtures:
    """The files of `steerlab-bench fixtures`."""

    def __init__(self, work):
        self.work = work
        with open(os.path.join(work, "fixtures.json")) as f:
            self.meta = json.load(f)
        n = self.meta["frames"]
        self.frames = torch.from_numpy(
            np.fromfile(os.path.join(work, "frames.u8"), np.uint8).reshape(n, *FRAME_SHAPE))
        self.steering = torch.from_numpy(
            np.fromfile(os.path.join(work, "steering.f32"), "<f4").reshape(n, 1).copy())

    def model(self, arch, nchw=False, device="cpu"):
        return load_model(arch, os.path.join(self.work, f"{arch}.init.safetensors"), nchw).to(device)

    def batches(self, count, batch, nchw=False, device="cpu"):
        """As steerlab's fixed_batches: step k holds frames k*batch .. (k+1)*batch-1, wrapping;
        channels-last unless `nchw`; on `device`."""
        n = self.frames.shape[0]
        out = []
        fmt = (lambda x: x) if nchw else channels_last
        for k in range(count):
            idx = torch.tensor([(k * batch + j) % n for j in range(batch)])
            out.append((normalize(fmt(self.frames[idx].to(device))),
                        (self.steering[idx] / TARGET_SCALE).to(device)))
        return out

    def jpegs(self):
        out = []
        for name in self.meta["jpegs"]:
            with open(os.path.join(self.work, name), "rb") as f:
                out.append(f.read())
        return out

    def luma_full(self):
        w, h = self.meta["jpeg_size"]
        raw = np.fromfile(os.path.join(self.work, "luma_full.u8"), np.uint8)
        return list(raw.reshape(-1, h, w))


def train_step(model, opt, xs, target, bf16=False):
    """One Adam step; `bf16`: the forward under autocast (bfloat16, on the batch's device type),
    loss in fp32."""
    opt.zero_grad(set_to_none=True)
    if bf16:
        with torch.autocast(xs.device.type, dtype=torch.bfloat16):
            out = model(xs)
        loss = F.mse_loss(out.float(), target)
    else:
        loss = F.mse_loss(model(xs), target)
    loss.backward()
    opt.step()
    return loss.item()


def captum_ig(model, xs, internal_batch_size):
    """Captum IG of the steering output in degrees; returns (attributions, delta, f_x, f_base)."""
    from captum.attr import IntegratedGradients

    model.eval()
    f = lambda z: model(z) * TARGET_SCALE  # noqa: E731  [B, 1], degrees
    base = black_baseline(xs)
    ig = IntegratedGradients(f)
    attr, delta = ig.attribute(
        xs, baselines=base, target=0, n_steps=50, method="gausslegendre",
        internal_batch_size=internal_batch_size, return_convergence_delta=True)
    return attr, delta, f, base


def prepare_cv2(buf, cv2):
    bgr = cv2.imdecode(np.frombuffer(buf, np.uint8), cv2.IMREAD_COLOR)
    crop = round(400 * bgr.shape[0] / 1200)
    small = cv2.resize(bgr[crop:], (200, 66), interpolation=cv2.INTER_AREA)
    ycrcb = cv2.cvtColor(small, cv2.COLOR_BGR2YCrCb)
    return np.ascontiguousarray(ycrcb.transpose(2, 0, 1)[[0, 2, 1]])  # planar Y, U=Cb, V=Cr


def canny_cv2(luma, cv2):
    blurred = cv2.GaussianBlur(luma, (7, 7), 1.4, borderType=cv2.BORDER_REPLICATE)
    return cv2.Canny(blurred, 15, 40, L2gradient=True)


def parallel_map(fn, items, threads):
    """fn over items: a plain loop at 1 thread, else a thread pool (OpenCV releases the GIL)."""
    if threads <= 1:
        return [fn(x) for x in items]
    with cf.ThreadPoolExecutor(threads) as ex:
        return list(ex.map(fn, items))


def synchronize(device):
    """Waits for a GPU's queued work (the clock stops after it); nothing on the CPU."""
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize(device)


class Workload:
    """One fixed amount of work per run(); items() is what one run processes."""

    flops = None  # FLOPs of one run where known (conv/matmul, torch.utils.flop_counter)
    device = "cpu"

    def run(self):
        raise NotImplementedError

    def items(self):
        raise NotImplementedError


def count_flops(fn):
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as fc:
        fn()
    return fc.get_total_flops()


class Train(Workload):
    def __init__(self, fx, arch, steps, batch, nchw=False, bf16=False, device="cpu"):
        self.device = device
        self.model = fx.model(arch, nchw, device)
        self.model.train()
        self.opt = adam(self.model)
        self.batches = fx.batches(steps, batch, nchw, device)
        # Counted on a throw-away copy so the timed model's state is untouched.
        m2 = fx.model(arch, nchw, device)
        m2.train()
        o2 = adam(m2)
        xs, t = self.batches[0]
        self.flops = count_flops(lambda: train_step(m2, o2, xs, t, bf16)) * len(self.batches)
        self.bf16 = bf16

    def run(self):
        for xs, t in self.batches:
            train_step(self.model, self.opt, xs, t, self.bf16)
        synchronize(self.device)

    def items(self):
        return sum(b[0].shape[0] for b in self.batches)


class Infer(Workload):
    def __init__(self, fx, arch, batches, batch, device="cpu"):
        self.device = device
        self.model = fx.model(arch, device=device).eval()
        self.batches = [b[0] for b in fx.batches(batches, batch, device=device)]
        with torch.inference_mode():
            self.flops = count_flops(lambda: self.model(self.batches[0])) * len(self.batches)

    def run(self):
        with torch.inference_mode():
            for xs in self.batches:
                (self.model(xs) * TARGET_SCALE)[0, 0].item()

    def items(self):
        return sum(b.shape[0] for b in self.batches)


class Ig(Workload):
    def __init__(self, fx, arch, images, internal_batch_size, device="cpu"):
        self.device = device
        self.model = fx.model(arch, device=device).eval()
        self.images = fx.frames[:images].clone().to(device)
        self.ibs = internal_batch_size
        # FLOPs: one point's forward + input gradient, times the 50 points of every image, plus
        # the forwards at the inputs and baselines (FlopCounterMode cannot wrap Captum itself).
        x = channels_last(normalize(self.images[:1])).requires_grad_(True)

        def point():  # backward() with frozen weights: the input gradient only, like IG
            self.model(x).sum().backward()

        with torch.no_grad():
            fwd = count_flops(lambda: self.model(x))
        flags = [p.requires_grad for p in self.model.parameters()]
        for p in self.model.parameters():
            p.requires_grad_(False)
        per_point = count_flops(point)
        for p, f in zip(self.model.parameters(), flags):
            p.requires_grad_(f)
        n = self.images.shape[0]
        self.flops = per_point * 50 * n + 2 * fwd * n

    def run(self):
        attr, _, _, _ = captum_ig(self.model, channels_last(normalize(self.images)), self.ibs)
        maps = attr.abs().sum(1)
        maps = maps / maps.sum((1, 2), keepdim=True)
        maps[0, 0, 0].item()

    def items(self):
        return self.images.shape[0]


class Epoch(Workload):
    """Shuffled epoch over the frames held as one uint8 tensor: a DataLoader whose sampler
    yields whole batches of indices (one gather per batch, no per-sample collate)."""

    def __init__(self, fx, steps, batch, nchw=False):
        from torch.utils.data import BatchSampler, DataLoader, RandomSampler, TensorDataset

        self.model = fx.model("pilotnet", nchw)
        self.fmt = (lambda x: x) if nchw else channels_last
        self.model.train()
        self.opt = adam(self.model)
        ds = TensorDataset(fx.frames, fx.steering)
        sampler = BatchSampler(RandomSampler(ds), batch_size=batch, drop_last=True)
        self.loader = DataLoader(ds, sampler=sampler, batch_size=None, num_workers=0)
        self.it = iter(self.loader)
        self.steps, self.batch = steps, batch

    def run(self):
        for _ in range(self.steps):
            try:
                x, s = next(self.it)
            except StopIteration:
                self.it = iter(self.loader)
                x, s = next(self.it)
            train_step(self.model, self.opt, normalize(self.fmt(x)), s / TARGET_SCALE)

    def items(self):
        return self.steps * self.batch


class Prepare(Workload):
    def __init__(self, fx, frames, threads, cv2):
        self.jpegs, self.frames, self.threads, self.cv2 = fx.jpegs(), frames, threads, cv2

    def run(self):
        j = self.jpegs
        parallel_map(lambda i: prepare_cv2(j[i % len(j)], self.cv2), range(self.frames), self.threads)

    def items(self):
        return self.frames


class Canny(Workload):
    def __init__(self, lumas, frames, threads, cv2):
        self.lumas, self.frames, self.threads, self.cv2 = lumas, frames, threads, cv2

    def run(self):
        ls = self.lumas
        parallel_map(lambda i: canny_cv2(ls[i % len(ls)], self.cv2), range(self.frames), self.threads)

    def items(self):
        return self.frames


def setup(work, name, threads, params):
    """The peer workload `name` (same names and parameters as steerlab-bench serve)."""
    import cv2

    torch.set_num_threads(threads)
    cv2.setNumThreads(1)  # parallelism is over frames (parallel_map), as on the steerlab side
    fx = Fixtures(work)
    p = lambda k, d: int(params.get(k, d))  # noqa: E731
    device = params.get("device", "cpu")
    if device != "cpu" and not name.endswith(("_train", "_train_nchw", "_train_bf16", "_infer", "_ig")):
        raise ValueError(f"workload {name!r} runs on the CPU only")  # as steerlab-bench serve
    d = {"device": device}
    if name == "pilotnet_train":
        return Train(fx, "pilotnet", p("steps", 5), p("batch", 128), **d)
    if name == "pilotnet_train_nchw":
        return Train(fx, "pilotnet", p("steps", 5), p("batch", 128), nchw=True, **d)
    if name == "resnet18_train":
        return Train(fx, "resnet18", p("steps", 5), p("batch", 32), **d)
    if name == "pilotnet_train_bf16":
        return Train(fx, "pilotnet", p("steps", 5), p("batch", 128), bf16=True, **d)
    if name == "resnet18_train_bf16":
        return Train(fx, "resnet18", p("steps", 5), p("batch", 32), bf16=True, **d)
    if name == "pilotnet_infer":
        return Infer(fx, "pilotnet", p("batches", 4), p("batch", 128), **d)
    if name == "resnet18_infer":
        return Infer(fx, "resnet18", p("batches", 4), p("batch", 128), **d)
    if name == "pilotnet_ig":
        return Ig(fx, "pilotnet", p("images", 20), p("batch", 200), **d)
    if name == "resnet18_ig":
        return Ig(fx, "resnet18", p("images", 5), p("batch", 50), **d)
    if name == "pilotnet_epoch":
        return Epoch(fx, p("steps", 10), p("batch", 128))
    if name == "pilotnet_epoch_nchw":
        return Epoch(fx, p("steps", 10), p("batch", 128), nchw=True)
    if name == "prepare":
        return Prepare(fx, p("frames", len(fx.meta["jpegs"])), threads, cv2)
    if name == "canny_small":
        lumas = [np.ascontiguousarray(f[0].numpy()) for f in fx.frames]
        return Canny(lumas, p("frames", 500), threads, cv2)
    if name == "canny_full":
        return Canny(fx.luma_full(), p("frames", 8), threads, cv2)
    raise ValueError(f"no peer for workload {name!r}")
