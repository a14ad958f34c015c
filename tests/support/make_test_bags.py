#!/usr/bin/env python3
"""Writes the rosbag2 test bags under testdata/bags/ with the `rosbags` package.

rosbags is an implementation of rosbag2 independent of ours, so replaying these bags tests our
reader against a third party. The frames are small (320x240) synthetic fiber images with ground
truth from our generator, made first with

    fiber-ends synth --out SYNTH --scenario dry_curved --n 5 --width 320 --height 240
    fiber-ends synth --out SYNTH --scenario dry_straight --n 2 --width 320 --height 240

and passed as `--synth SYNTH`: they are copied to frames/frame_NN.png with their ground truth
frame_NN.json (dry_curved 0-4, then dry_straight 0-1). Without --synth the script draws simple
stand-in frames itself (separate dark curves; ground truth = the drawn ends).

Usage: .venv/bin/python tests/support/make_test_bags.py [--synth SYNTH] [--out testdata/bags]
Needs: rosbags, numpy. Deterministic: the same inputs write the same bags.
"""

from __future__ import annotations

import argparse
import json
import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

WIDTH, HEIGHT = 320, 240
FRAMES = 5
# Header stamps start here and advance at 15 fps; bag (reception) times lag by 4 ms.
START_NS = 1_765_000_000_000_000_000
PERIOD_NS = 66_666_666
LATENCY_NS = 4_000_000
TYPESTORE = get_typestore(Stores.ROS2_KILTED)
Image = TYPESTORE.types['sensor_msgs/msg/Image']
CompressedImage = TYPESTORE.types['sensor_msgs/msg/CompressedImage']
Header = TYPESTORE.types['std_msgs/msg/Header']
Time = TYPESTORE.types['builtin_interfaces/msg/Time']
String = TYPESTORE.types['std_msgs/msg/String']


def png_gray8(pixels: np.ndarray) -> bytes:
    """Encodes an 8-bit grayscale image as PNG (no image library needed)."""
    height, width = pixels.shape
    raw = b''.join(b'\x00' + pixels[row].tobytes() for row in range(height))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack('>I', len(data))
            + kind
            + data
            + struct.pack('>I', zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    ihdr = struct.pack('>IIBBBBB', width, height, 8, 0, 0, 0, 0)
    return (
        b'\x89PNG\r\n\x1a\n'
        + chunk(b'IHDR', ihdr)
        + chunk(b'IDAT', zlib.compress(raw, 9))
        + chunk(b'IEND', b'')
    )


def read_png_gray8(data: bytes) -> np.ndarray:
    """Decodes an 8-bit grayscale, non-interlaced PNG (what `fiber-ends synth` writes)."""
    if data[:8] != b'\x89PNG\r\n\x1a\n':
        raise ValueError('not a PNG')
    pos, idat, header = 8, b'', None
    while pos < len(data):
        (length,) = struct.unpack('>I', data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        if kind == b'IHDR':
            header = struct.unpack('>IIBBBBB', body)
        elif kind == b'IDAT':
            idat += body
        pos += 12 + length
    width, height, depth, colour, _, _, interlace = header
    if (depth, colour, interlace) != (8, 0, 0):
        raise ValueError(f'unsupported PNG (depth {depth}, colour {colour}, interlace {interlace})')
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(height, width + 1)
    out = np.zeros((height, width), dtype=np.int32)
    for y in range(height):
        kind, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        above = out[y - 1] if y else np.zeros(width, dtype=np.int32)
        if kind == 0:
            out[y] = line
        elif kind == 2:
            out[y] = (line + above) & 0xFF
        else:
            # Sub, Average and Paeth depend on the pixel to the left: one pixel at a time.
            row = out[y]
            for x in range(width):
                left = row[x - 1] if x else 0
                up_left = above[x - 1] if x else 0
                if kind == 1:
                    predictor = left
                elif kind == 3:
                    predictor = (left + above[x]) // 2
                elif kind == 4:
                    p = left + above[x] - up_left
                    pa, pb, pc = abs(p - left), abs(p - above[x]), abs(p - up_left)
                    predictor = left if pa <= pb and pa <= pc else (above[x] if pb <= pc else up_left)
                else:
                    raise ValueError(f'bad PNG filter {kind}')
                row[x] = (line[x] + predictor) & 0xFF
    return out.astype(np.uint8)


def synth_frames(synth: Path, out: Path) -> list[np.ndarray]:
    """Copies the generator's frames and ground truth to frames/frame_NN.*; returns the pixels."""
    names = [f'dry_curved_{i:04d}' for i in range(FRAMES)] + [f'dry_straight_{i:04d}' for i in range(2)]
    frames = []
    for index, name in enumerate(names):
        png = (synth / f'{name}.png').read_bytes()
        pixels = read_png_gray8(png)
        if pixels.shape != (HEIGHT, WIDTH):
            raise ValueError(f'{name}.png is {pixels.shape[1]}x{pixels.shape[0]}, expected {WIDTH}x{HEIGHT}')
        (out / 'frames' / f'frame_{index:02d}.png').write_bytes(png)
        shutil.copy(synth / f'{name}.json', out / 'frames' / f'frame_{index:02d}.json')
        frames.append(pixels)
    return frames


def draw_frame(rng: np.random.Generator) -> tuple[np.ndarray, list[dict]]:
    """A bright background with 3 or 4 dark curved fibers; returns the image and its truth."""
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
    image = np.full((HEIGHT, WIDTH), 200.0) + rng.normal(0.0, 6.0, (HEIGHT, WIDTH))
    fibers = []
    occupied = np.zeros((HEIGHT, WIDTH), dtype=bool)
    count = int(rng.integers(3, 5))
    attempts = 0
    while len(fibers) < count and attempts < 200:
        attempts += 1
        # Ends well inside the image so no fiber touches the border.
        start = rng.uniform([30, 30], [WIDTH - 30, HEIGHT - 30])
        end = rng.uniform([30, 30], [WIDTH - 30, HEIGHT - 30])
        if np.linalg.norm(end - start) < 90:
            continue
        normal = np.array([-(end - start)[1], (end - start)[0]])
        normal /= np.linalg.norm(normal)
        control = (start + end) / 2 + normal * rng.uniform(-20, 20)
        half_width = float(rng.uniform(1.8, 2.6))
        t = np.linspace(0.0, 1.0, 400)[:, None]
        curve = (1 - t) ** 2 * start + 2 * (1 - t) * t * control + t**2 * end
        mask = np.zeros((HEIGHT, WIDTH), dtype=bool)
        margin = np.zeros((HEIGHT, WIDTH), dtype=bool)
        for x, y in curve:
            distance2 = (xx - x) ** 2 + (yy - y) ** 2
            mask |= distance2 <= half_width**2
            margin |= distance2 <= (half_width + 6) ** 2
        # Separate objects only, so each drawn fiber is one connected component.
        if (margin & occupied).any():
            continue
        occupied |= mask
        image[mask] = 60.0 + rng.normal(0.0, 5.0, int(mask.sum()))
        fibers.append(
            {
                'index': len(fibers),
                'ends_px': [[float(start[0]), float(start[1])], [float(end[0]), float(end[1])]],
                'half_width_px': half_width,
            }
        )
    return np.clip(image, 0, 255).astype(np.uint8), fibers


def header(index: int, frame_id: str = 'camera') -> object:
    stamp = START_NS + index * PERIOD_NS
    return Header(stamp=Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000), frame_id=frame_id)


def image_msg(index: int, pixels: np.ndarray) -> object:
    return Image(
        header=header(index),
        height=HEIGHT,
        width=WIDTH,
        encoding='mono8',
        is_bigendian=0,
        step=WIDTH,
        data=pixels.reshape(-1).copy(),
    )


def compressed_msg(index: int, pixels: np.ndarray) -> object:
    return CompressedImage(
        header=header(index),
        format='mono8; png compressed',
        data=np.frombuffer(png_gray8(pixels), dtype=np.uint8),
    )


def bag_time(index: int) -> int:
    return START_NS + index * PERIOD_NS + LATENCY_NS


def write_bag(
    path: Path,
    storage: StoragePlugin,
    messages: list[tuple[str, str, int, object]],
    *,
    compress: bool = False,
    little_endian: bool = True,
) -> None:
    """Writes (topic, type, bag time, message) tuples into a new rosbag2 at `path`."""
    writer = Writer(path, version=9, storage_plugin=storage)
    if compress:
        # For MCAP, rosbags' storage compression is zstd-compressed chunks.
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        connections = {}
        for topic, msgtype, _, _ in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
        for topic, msgtype, stamp, message in messages:
            data = TYPESTORE.serialize_cdr(message, msgtype, little_endian=little_endian)
            writer.write(connections[topic], stamp, data)


def merge_split(parts: list[Path], target: Path) -> None:
    """Joins single-file bags into one split bag, as `ros2 bag record --max-bag-size` leaves it."""
    target.mkdir()
    infos = []
    for number, part in enumerate(parts):
        meta = json.loads(json.dumps(_load_yaml(part / 'metadata.yaml')))
        info = meta['rosbag2_bagfile_information']
        (source,) = info['relative_file_paths']
        name = f'{target.name}_{number}.mcap'
        shutil.move(part / source, target / name)
        info['files'][0]['path'] = name
        infos.append(info)
        shutil.rmtree(part)
    merged = infos[0]
    merged['relative_file_paths'] = [info['files'][0]['path'] for info in infos]
    merged['files'] = [info['files'][0] for info in infos]
    start = min(info['starting_time']['nanoseconds_since_epoch'] for info in infos)
    end = max(
        info['starting_time']['nanoseconds_since_epoch'] + info['duration']['nanoseconds']
        for info in infos
    )
    merged['starting_time']['nanoseconds_since_epoch'] = start
    merged['duration']['nanoseconds'] = end - start
    merged['message_count'] = sum(info['message_count'] for info in infos)
    for topic in merged['topics_with_message_count']:
        topic['message_count'] = merged['message_count']
    _dump_yaml({'rosbag2_bagfile_information': merged}, target / 'metadata.yaml')


def _load_yaml(path: Path) -> dict:
    from ruamel.yaml import YAML

    return YAML(typ='safe').load(path.read_text())


def _dump_yaml(data: dict, path: Path) -> None:
    from ruamel.yaml import YAML

    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    with path.open('w') as out:
        yaml.dump(data, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', type=Path, default=Path(__file__).parents[2] / 'testdata' / 'bags')
    parser.add_argument('--synth', type=Path, help='directory written by `fiber-ends synth` (see above)')
    args = parser.parse_args()
    out: Path = args.out
    if out.exists():
        shutil.rmtree(out)
    (out / 'frames').mkdir(parents=True)

    if args.synth:
        frames = synth_frames(args.synth, out)
    else:
        rng = np.random.default_rng(20261213)
        frames = []
        for index in range(FRAMES + 2):
            pixels, fibers = draw_frame(rng)
            (out / 'frames' / f'frame_{index:02d}.png').write_bytes(png_gray8(pixels))
            truth = {'width': WIDTH, 'height': HEIGHT, 'fibers': fibers}
            (out / 'frames' / f'frame_{index:02d}.json').write_text(json.dumps(truth, indent=1) + '\n')
            frames.append(pixels)

    raw = '/camera/image_raw'
    mono = [(raw, Image.__msgtype__, bag_time(i), image_msg(i, frames[i])) for i in range(FRAMES)]
    write_bag(out / 'mono8_mcap', StoragePlugin.MCAP, mono, compress=True)
    write_bag(out / 'mono8_db3', StoragePlugin.SQLITE3, mono)
    write_bag(out / 'mono8_cdr_be_mcap', StoragePlugin.MCAP, mono[:2], little_endian=False)

    write_bag(out / 'split_part_a', StoragePlugin.MCAP, mono[:3], compress=True)
    write_bag(out / 'split_part_b', StoragePlugin.MCAP, mono[3:], compress=True)
    merge_split([out / 'split_part_a', out / 'split_part_b'], out / 'split_mcap')

    compressed = [
        (f'{raw}/compressed', CompressedImage.__msgtype__, bag_time(i), compressed_msg(i, frames[i]))
        for i in range(FRAMES)
    ]
    write_bag(out / 'compressed_png_mcap', StoragePlugin.MCAP, compressed, compress=True)

    # Two cameras and a non-image topic: replay must ask which camera.
    two = []
    for i in range(3):
        two.append((raw, Image.__msgtype__, bag_time(i), image_msg(i, frames[i])))
        second = image_msg(i, frames[FRAMES + (i % 2)])
        two.append(('/camera2/image_raw', Image.__msgtype__, bag_time(i) + 1000, second))
        two.append(('/notes', String.__msgtype__, bag_time(i) + 2000, String(data=f'frame {i}')))
    write_bag(out / 'two_cameras_mcap', StoragePlugin.MCAP, two, compress=True)

    for bag in sorted(out.iterdir()):
        size = sum(f.stat().st_size for f in bag.rglob('*') if f.is_file())
        print(f'{bag.name}: {size / 1e6:.2f} MB')


if __name__ == '__main__':
    main()
