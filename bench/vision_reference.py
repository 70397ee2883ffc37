"""tandem's camera encoder (VisualEncoder, src/policy/networks.cpp: ResNet trunk with GroupNorm,
spatial-softmax keypoints, Linear + ReLU) written in Debian's python3-torch, eager mode, one
thread, for a side-by-side speed comparison with tandem_policy_bench's BM_VisionEncoderTrainStep
and BM_VisionEncode. Usage: /usr/bin/python3 bench/vision_reference.py"""
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


class Block(nn.Module):
    def __init__(self, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.norm1 = nn.GroupNorm(cout // 16, cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.norm2 = nn.GroupNorm(cout // 16, cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False),
                                      nn.GroupNorm(cout // 16, cout))

    def forward(self, x):
        identity = self.down(x) if self.down is not None else x
        y = F.relu(self.norm1(self.conv1(x)))
        return F.relu(self.norm2(self.conv2(y)) + identity)


class Encoder(nn.Module):
    def __init__(self, width, crop, keypoints=32, features=64):
        super().__init__()
        self.crop = crop
        self.stem = nn.Conv2d(3, width, 7, 2, 3, bias=False)
        self.stem_norm = nn.GroupNorm(width // 16, width)
        blocks, cin = [], width
        for stage in range(4):
            cout = width << stage
            for b in range(2):
                blocks.append(Block(cin, cout, 2 if stage > 0 and b == 0 else 1))
                cin = cout
        self.blocks = nn.Sequential(*blocks)
        self.maps = nn.Conv2d(cin, keypoints, 1)
        self.projection = nn.Linear(2 * keypoints, features)

    def forward(self, x):
        n, _, h, w = x.shape
        c = self.crop
        if self.training:  # one offset per image, as tandem's crop_images
            tops = (torch.rand(n) * (h - c)).long().tolist()
            lefts = (torch.rand(n) * (w - c)).long().tolist()
            x = torch.stack([x[i, :, t:t + c, l:l + c] for i, (t, l) in enumerate(zip(tops, lefts))])
        else:
            t, l = round((h - c) / 2), round((w - c) / 2)
            x = x[:, :, t:t + c, l:l + c]
        x = F.max_pool2d(F.relu(self.stem_norm(self.stem(x))), 3, 2, 1)
        maps = self.maps(self.blocks(x))
        n, k, mh, mw = maps.shape
        attention = F.softmax(maps.reshape(n, k, mh * mw), -1)
        xs = torch.linspace(-1, 1, mw).repeat(mh)
        ys = torch.linspace(-1, 1, mh).repeat_interleave(mw)
        kp = torch.stack([(attention * xs).sum(-1), (attention * ys).sum(-1)], -1).reshape(n, 2 * k)
        return F.relu(self.projection(kp))


def main():
    torch.set_num_threads(1)
    torch.manual_seed(1)
    for width, side in ((16, 84), (16, 64), (32, 84)):
        cameras = [Encoder(width, side - 8), Encoder(width, side - 8)]
        params = [p for c in cameras for p in c.parameters()]
        optimizer = torch.optim.AdamW(params, lr=3e-4)
        images = torch.rand(128, 3, side, side) * 2 - 1
        times = []
        for _ in range(4):  # the first is warm-up
            start = time.perf_counter()
            optimizer.zero_grad()
            loss = sum(c(images).square().mean() for c in cameras)
            loss.backward()
            optimizer.step()
            times.append(time.perf_counter() - start)
        train_ms = 1000 * sum(times[1:]) / 3
        for c in cameras:
            c.eval()
        frames = torch.rand(2, 3, side, side) * 2 - 1
        with torch.inference_mode():
            for c in cameras:
                c(frames)
            start = time.perf_counter()
            for _ in range(20):
                for c in cameras:
                    c(frames)
            encode_ms = 1000 * (time.perf_counter() - start) / 20
        print(f"python3-torch width {width} {side}px: train step (2 cameras x 128 images) "
              f"{train_ms:.1f} ms, encode (2 cameras x 2 frames) {encode_ms:.2f} ms")


if __name__ == "__main__":
    main()
