"""glTF's binary buffer: 4-byte-aligned buffer views and the accessors that type them.

glTF 2.0 stores every array in one binary buffer; a *buffer view* is a byte range of it, an
*accessor* says how to read a view (component type, element type, count). The constants are
the specification's (Khronos glTF 2.0, §3.6 and §5.1).
"""

from __future__ import annotations

import numpy as np

from ...errors import BadInputError

FLOAT, UNSIGNED_BYTE, UNSIGNED_SHORT, UNSIGNED_INT = 5126, 5121, 5123, 5125
#: NumPy dtype -> glTF component type, and back.
COMPONENT = {np.dtype(np.float32): FLOAT, np.dtype(np.uint8): UNSIGNED_BYTE,
             np.dtype(np.uint16): UNSIGNED_SHORT, np.dtype(np.uint32): UNSIGNED_INT}
DTYPE = {v: k for k, v in COMPONENT.items()}
#: Components per element -> glTF element type, and back.
TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
WIDTH = {v: k for k, v in TYPE.items()}
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
LINEAR, LINEAR_MIPMAP_LINEAR = 9729, 9987


def pygltflib():
    """The pygltflib module, or a one-line error saying how to install it."""
    try:
        import pygltflib
    except ImportError:  # optional dependency: fail only when glTF is used
        raise BadInputError("glTF export needs pygltflib: pip install pygltflib") from None
    return pygltflib


class Buffer:
    """Accumulates 4-byte-aligned buffer views and their accessors for one GLB buffer.

    ``self.gltf`` is the document being built (a ``pygltflib.GLTF2``); :meth:`view` and
    :meth:`accessor` append to its ``bufferViews`` and ``accessors`` and return the new index.
    """

    def __init__(self, g):
        self.g, self.gltf, self.chunks, self.length = g, g.GLTF2(), [], 0

    def view(self, data, target=None, stride=None):
        """Append ``data`` (bytes) as a buffer view, starting at a multiple of 4 bytes."""
        pad = -self.length % 4
        self.chunks.append(b"\0" * pad)
        self.length += pad
        self.gltf.bufferViews.append(self.g.BufferView(
            buffer=0, byteOffset=self.length, byteLength=len(data), target=target,
            byteStride=stride))
        self.chunks.append(data)
        self.length += len(data)
        return len(self.gltf.bufferViews) - 1

    def accessor(self, array, kind=None, *, target=None, normalized=False, bounds=False):
        """Append ``array`` ((count,) or (count, width)) as a view plus an accessor.

        Vertex attributes (``target=ARRAY_BUFFER``) whose elements are not a multiple of 4
        bytes get a padded stride, as the specification requires; ``bounds`` records the
        per-component min and max (required for positions and animation inputs).
        """
        array = np.ascontiguousarray(array)
        flat = array.reshape(len(array), -1)
        width = flat.shape[1]
        element = flat.dtype.itemsize * width
        stride = None
        if target == ARRAY_BUFFER and element % 4:  # vertex elements must be 4-byte aligned
            stride = element + (-element % 4)
            padded = np.zeros((len(flat), stride), dtype=np.uint8)
            padded[:, :element] = flat.view(np.uint8).reshape(len(flat), element)
            data = padded.tobytes()
        else:
            data = flat.tobytes()
        extra = {}
        if bounds:
            extra = dict(min=flat.min(axis=0).astype(float).tolist(),
                         max=flat.max(axis=0).astype(float).tolist())
        self.gltf.accessors.append(self.g.Accessor(
            bufferView=self.view(data, target, stride), componentType=COMPONENT[flat.dtype],
            normalized=normalized or None, count=len(flat), type=kind or TYPE[width], **extra))
        return len(self.gltf.accessors) - 1

    def blob(self):
        """The buffer's bytes, padded to a multiple of 4."""
        self.chunks.append(b"\0" * (-self.length % 4))
        return b"".join(self.chunks)


def read_accessor(gltf, blob, index):
    """An accessor's data as a NumPy array: (count,) for scalars, else (count, width)."""
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    dtype = DTYPE[acc.componentType]
    width = WIDTH[acc.type]
    stride = view.byteStride or dtype.itemsize * width
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    data = np.ndarray((acc.count, width), dtype=dtype, buffer=blob, offset=start,
                      strides=(stride, dtype.itemsize)).copy()
    return data if width > 1 else data[:, 0]
