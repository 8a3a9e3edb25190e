#!/usr/bin/env python3
"""Check a GSD file written by foam's native writer (src/gsd.rs) with the gsd package.

Usage::

    python3 check_gsd.py FILE.gsd EXPECTED.json

Exit status 0 when every check passes, 1 (with a message on stderr) otherwise.

EXPECTED.json::

    {
      "frames": 3,                  # number of frames the reader must see
      "N": 4,                       # particles/N in every frame
      "types": ["A", "B"],          # particles/types (frame 0)
      "first": FRAME, "last": FRAME # frame 0 and frame frames-1; omit when frames == 0
    }

    FRAME = {
      "position": [[x, y, z], ...], "diameter": [...], "typeid": [...],
      # optional:
      "step": 1000, "box": [Lx, Ly, Lz, xy, xz, yz], "image": [[ix, iy, iz], ...],
      "log": {"name": value, ...}   # each log/<name>, a 1x1 float64 chunk
      "particle_log_sums": {"name": "scalar"}
                                    # log/particles/<name> (float32, N) sums to
                                    # log/<scalar> (to float32 precision)
    }

The file is read three ways: the HOOMD schema layer (``gsd.hoomd.open``), the
C file layer (``gsd.fl.open``, checking chunk types and shapes), and the
pure-Python reader (``gsd.pygsd``), which parses the index independently of
the C code. Every frame is read, not only the first and last.
"""

import json
import sys

import gsd.fl
import gsd.hoomd
import gsd.pygsd
import gsd.version
import numpy

# Per-frame chunks and the (dtype, columns) the HOOMD schema gives them; a
# column count of None means a 1-D array (M == 1) as gsd.fl returns it.
PER_FRAME_CHUNKS = {
    'configuration/step': (numpy.uint64, None),
    'configuration/box': (numpy.float32, None),
    'particles/N': (numpy.uint32, None),
    'particles/position': (numpy.float32, 3),
    'particles/diameter': (numpy.float32, None),
    'particles/typeid': (numpy.uint32, None),
    'particles/image': (numpy.int32, 3),
}
FRAME0_CHUNKS = {
    'configuration/dimensions': (numpy.uint8, None),
    'particles/types': (numpy.uint8, 'any'),
}


class CheckError(Exception):
    """A property of the file differs from the expectation."""


def require(condition, message):
    """Raise CheckError(message) unless condition holds."""
    if not condition:
        raise CheckError(message)


def require_close(actual, expected, what):
    """Compare float data at float32 precision."""
    actual = numpy.asarray(actual)
    expected = numpy.asarray(expected, dtype=numpy.float64)
    require(
        actual.shape == expected.shape,
        f'{what}: shape {actual.shape}, expected {expected.shape}',
    )
    require(
        numpy.allclose(actual, expected.astype(numpy.float32), rtol=1e-6, atol=0),
        f'{what}: {actual.tolist()} != {expected.tolist()}',
    )


def require_equal(actual, expected, what):
    """Compare integer data exactly."""
    actual = numpy.asarray(actual)
    expected = numpy.asarray(expected)
    require(
        actual.shape == expected.shape and numpy.array_equal(actual, expected),
        f'{what}: {actual.tolist()} != {expected.tolist()}',
    )


def check_frame(frame, expected, label):
    """Check one gsd.hoomd.Frame against an expected FRAME dict."""
    p = frame.particles
    require_close(p.position, expected['position'], f'{label} particles/position')
    require_close(p.diameter, expected['diameter'], f'{label} particles/diameter')
    require_equal(p.typeid, expected['typeid'], f'{label} particles/typeid')
    if 'image' in expected:
        require_equal(p.image, expected['image'], f'{label} particles/image')
    if 'step' in expected:
        require(
            int(frame.configuration.step) == expected['step'],
            f'{label} configuration/step: {frame.configuration.step}',
        )
    if 'box' in expected:
        require_close(frame.configuration.box, expected['box'], f'{label} box')
    for name, value in expected.get('log', {}).items():
        require(name in frame.log, f'{label}: log/{name} missing')
        data = frame.log[name]
        require(
            data.dtype == numpy.float64 and data.shape == (1,),
            f'{label} log/{name}: {data.dtype} {data.shape}, expected float64 (1,)',
        )
        require(data[0] == value, f'{label} log/{name}: {data[0]} != {value}')
    for name, scalar in expected.get('particle_log_sums', {}).items():
        key = f'particles/{name}'
        require(key in frame.log, f'{label}: log/{key} missing')
        data = frame.log[key]
        require(
            data.dtype == numpy.float32 and data.shape == (frame.particles.N,),
            f'{label} log/{key}: {data.dtype} {data.shape}',
        )
        total, want = float(data.astype(numpy.float64).sum()), float(frame.log[scalar][0])
        require(
            abs(total - want) <= 1e-5 * max(abs(want), 1e-12),
            f'{label} log/{key} sums to {total}, log/{scalar} is {want}',
        )


def check_hoomd(path, expected):
    """Read every frame through gsd.hoomd and compare the first and last."""
    n_frames = expected['frames']
    with gsd.hoomd.open(path, 'r') as traj:
        require(len(traj) == n_frames, f'gsd.hoomd: {len(traj)} frames, expected {n_frames}')
        for i, frame in enumerate(traj):
            label = f'frame {i}'
            require(
                frame.configuration.dimensions == 2,
                f'{label}: dimensions {frame.configuration.dimensions}',
            )
            require(frame.particles.N == expected['N'], f'{label}: N {frame.particles.N}')
            require(
                frame.particles.types == expected['types'],
                f'{label}: types {frame.particles.types}, expected {expected["types"]}',
            )
            if i == 0:
                check_frame(frame, expected['first'], label)
            if i == n_frames - 1:
                check_frame(frame, expected['last'], label)


def check_chunk_layout(read_chunk, frame, chunks, n, label):
    """Check dtype and shape of the named chunks of one frame."""
    for name, (dtype, columns) in chunks.items():
        data = read_chunk(frame=frame, name=name)
        require(data.dtype == dtype, f'{label} {name}: dtype {data.dtype}, expected {dtype}')
        if name == 'configuration/box':
            shape_ok = data.shape == (6,)
        elif name in ('configuration/step', 'configuration/dimensions', 'particles/N'):
            shape_ok = data.shape == (1,)
        elif columns == 'any':
            shape_ok = data.ndim == 2
        elif columns is None:
            shape_ok = data.shape == (n,)
        else:
            shape_ok = data.shape == (n, columns)
        require(shape_ok, f'{label} {name}: shape {data.shape}')


def check_file_layer(path, expected):
    """Check the header and every frame's chunks through gsd.fl (the C reader)."""
    n_frames, n = expected['frames'], expected['N']
    with gsd.fl.open(path, 'r') as f:
        require(f.schema == 'hoomd', f'schema {f.schema!r}')
        require(tuple(f.schema_version) == (1, 4), f'schema_version {f.schema_version}')
        require(tuple(f.gsd_version) == (2, 0), f'gsd_version {f.gsd_version}')
        require(f.nframes == n_frames, f'gsd.fl: {f.nframes} frames, expected {n_frames}')
        for i in range(n_frames):
            check_chunk_layout(f.read_chunk, i, PER_FRAME_CHUNKS, n, f'gsd.fl frame {i}')
            if i > 0:
                for name in FRAME0_CHUNKS:
                    require(not f.chunk_exists(frame=i, name=name), f'frame {i} has {name}')
        if n_frames > 0:
            check_chunk_layout(f.read_chunk, 0, FRAME0_CHUNKS, n, 'gsd.fl frame 0')
            require(f.read_chunk(frame=0, name='configuration/dimensions')[0] == 2, 'dimensions')
            for name in f.find_matching_chunk_names('log/'):
                data = f.read_chunk(frame=0, name=name)
                if name.startswith('log/particles/'):
                    layout_ok = data.dtype == numpy.float32 and data.shape == (n,)
                else:
                    layout_ok = data.dtype == numpy.float64 and data.shape == (1,)
                require(layout_ok, f'{name} layout: {data.dtype} {data.shape}')


def check_pygsd(path, expected):
    """Read the last frame's positions with the pure-Python reader."""
    n_frames = expected['frames']
    with open(path, 'rb') as stream:
        f = gsd.pygsd.GSDFile(stream)
        require(f.nframes == n_frames, f'gsd.pygsd: {f.nframes} frames, expected {n_frames}')
        if n_frames > 0:
            position = f.read_chunk(frame=n_frames - 1, name='particles/position')
            require_close(position, expected['last']['position'], 'gsd.pygsd position')


def check(path, expected):
    """Run all checks; raise CheckError on the first failure."""
    check_file_layer(path, expected)
    check_hoomd(path, expected)
    check_pygsd(path, expected)


def main(argv):
    """Command-line entry point: returns the exit status."""
    if len(argv) != 3:
        print(f'usage: {argv[0]} FILE.gsd EXPECTED.json', file=sys.stderr)
        return 1
    path, expected_path = argv[1], argv[2]
    try:
        with open(expected_path) as stream:
            expected = json.load(stream)
        check(path, expected)
    except CheckError as error:
        print(f'{path}: {error}', file=sys.stderr)
        return 1
    except Exception as error:  # a reader that refuses the file is a failure too
        print(f'{path}: {type(error).__name__}: {error}', file=sys.stderr)
        return 1
    print(f'{path}: OK ({expected["frames"]} frames, gsd {gsd.version.version})')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
