"""Neighbour search on a global cell grid.

The grid is anchored at the origin with a fixed cell size, so every rank
computes the same integer cell coordinates for the same point; a rank only
allocates the block of cells its particles (owned and ghosts) occupy.
Particles are sorted by (cell, id): a particle's sums then run over its
neighbour cells in a fixed offset order and, within a cell, in id order,
whatever the decomposition (docs/architecture.md section 4) -- the basis of results
that agree to the last bit on any rank count.

``cells_per_cutoff`` k > 1 makes cells of size cutoff/k, so fewer candidates
lie outside the cutoff sphere (27 cells of size l h hold 6.4 times the
sphere's volume, 125 of size l h / 2 only 3.7 times after pruning corners).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

# Every compiled (not inlined) function here says fastmath=False although it is numba's
# default: numba passes a caller's fastmath on to the callees that do not set it, and
# keeps one compiled version per signature.  Called first from the fast mode's loops,
# select_within would otherwise be compiled with fused multiply-adds in r^2 and then
# serve the bitwise loops too (their bits would depend on which loop ran first).


#: more cells than this (and than 8 per particle) in one rank's block is refused:
#: the cell index alone would take > 0.5 GB, and far beyond it int64 cell
#: coordinates overflow (kernel.h = 1e-10 in a tube of length 100 asked for 1.8 TiB)
MAX_CELLS = 2**26


class GridTooLarge(ValueError):
    """The cell grid of this cell size over these positions would not fit in memory."""

    def __init__(self, cells: float, extent: float, cell_size: float):
        self.cells, self.extent, self.cell_size = cells, extent, cell_size
        super().__init__(f"cells of size {cell_size:g} over particles spread across "
                         f"{extent:g} number {cells:.3g} (limit {MAX_CELLS})")


@dataclass
class CellGrid:
    """Particles sorted by (cell, id) and the start of each cell's run.

    Attributes
    ----------
    order : int64 array
        Sorted position -> index in the unsorted input.
    cell_start : int64 array
        cell_start[c] .. cell_start[c+1] are the sorted rows in cell c.
    cell_coord : (n, 3) int64 array
        Each sorted particle's cell coordinates relative to ``lo``.
    dims : (3,) int64 array
        Cells per axis in this rank's block.
    lo : (3,) int64 array
        Global cell coordinates of the block's first cell.
    cell_size : float
    cutoff : float
    dim : int
    offsets : (m, 3) int64 array
        Neighbour-cell offsets that can hold a particle within the cutoff (computed
        when first asked for: with cells much smaller than the cutoff, as adaptive h
        makes them, only the loops that walk the whole cutoff need them).
    """

    order: np.ndarray
    cell_start: np.ndarray
    cell_coord: np.ndarray
    dims: np.ndarray
    lo: np.ndarray
    cell_size: float
    cutoff: float
    dim: int

    @cached_property
    def offsets(self) -> np.ndarray:
        return neighbour_offsets(self.dim, self.cutoff / self.cell_size)


def neighbour_offsets(dim: int, k: float) -> np.ndarray:
    """Cell offsets (dz, dy, dx order) whose nearest points lie within k cells."""
    # a fresh copy of the cached table: every step builds a grid, and the list
    # below costs ~0.1 ms in Python (a tenth of a small disc's step)
    return _offsets_table(int(dim), float(k)).copy()


@functools.lru_cache(maxsize=None)
def _offsets_table(dim: int, k: float) -> np.ndarray:
    n = int(np.ceil(k))
    rng = range(-n, n + 1)
    out = []
    for oz in (rng if dim >= 3 else [0]):
        for oy in (rng if dim >= 2 else [0]):
            for ox in rng:
                gap = sum(max(abs(o) - 1, 0) ** 2 for o in (ox, oy, oz))
                if gap < k * k:
                    out.append((ox, oy, oz))
    return np.array(out, dtype=np.int64).reshape(-1, 3)


def build_cell_grid(position: np.ndarray, ids: np.ndarray, cutoff: float, dim: int,
                    cells_per_cutoff: int = 1, cell_size: float | None = None) -> CellGrid:
    """Sort points into the global grid of cells of size cutoff / cells_per_cutoff.

    Parameters
    ----------
    position : (n, 3) float array
    ids : (n,) int array
        Global particle ids (the tie-break inside a cell).
    cutoff : float
        Interaction radius.
    dim : int
        Axes beyond ``dim`` are ignored (one cell layer).
    cells_per_cutoff : int, default 1
    cell_size : float, optional
        Cells of this size instead (adaptive h: a typical support, the loops walking
        each target's own reach); it must be the same on every rank.
    """
    if not cutoff > 0:
        raise ValueError(f"cutoff must be positive, got {cutoff}")
    if cell_size is None:
        cell_size = cutoff / int(cells_per_cutoff)
    elif not cell_size > 0:
        raise ValueError(f"cell_size must be positive, got {cell_size}")
    n = position.shape[0]
    lo = np.zeros(3, np.int64)
    dims = np.ones(3, np.int64)
    if n:
        # the cells' extent in the floats first, so that a grid too large for memory is
        # refused before any integer conversion (far beyond it int64 coordinates overflow)
        cmin, cmax = _cell_extent(position, dim, cell_size)
        span = cmax - cmin + 1.0
        if float(np.prod(span)) > max(MAX_CELLS, 8 * n):
            extent = float(np.max(np.ptp(position[:, :dim], axis=0)))
            raise GridTooLarge(float(np.prod(span)), extent, cell_size)
        lo[:dim] = cmin.astype(np.int64)
        dims[:dim] = cmax.astype(np.int64) - lo[:dim] + 1
    order, cell_start, cell_coord, crowded = _sort_into_cells(position, ids, dim, cell_size,
                                                              lo, dims, CELL_SORT_MAX)
    if crowded:
        # a cell holds more than CELL_SORT_MAX rows: sort by (cell, id) in numpy instead of
        # the insertion sort within each cell (the same order: both are stable)
        rel = cell_coord
        lin = (rel[:, 2] * dims[1] + rel[:, 1]) * dims[0] + rel[:, 0]
        order = np.lexsort((ids, lin)).astype(np.int64)
        cell_coord = np.ascontiguousarray(rel[order])
    return CellGrid(order, cell_start, cell_coord, dims, lo, float(cell_size), float(cutoff),
                    int(dim))


#: build_cell_grid sorts each cell's rows by id with an insertion sort up to this many rows
#: in a cell (beyond, numpy's lexsort of the whole set)
CELL_SORT_MAX = 64


@njit(cache=True, fastmath=False)
def _cell_extent(position, dim, cell_size):
    """min and max over the rows of floor(x_a / cell_size) on the first ``dim`` axes."""
    cmin = np.full(dim, np.inf)
    cmax = np.full(dim, -np.inf)
    for i in range(position.shape[0]):
        for a in range(dim):
            c = np.floor(position[i, a] / cell_size)
            cmin[a] = min(cmin[a], c)
            cmax[a] = max(cmax[a], c)
    return cmin, cmax


@njit(cache=True, fastmath=False)
def _sort_into_cells(position, ids, dim, cell_size, lo, dims, sort_max):
    """Rows sorted by (linear cell, id), stable: a counting sort by cell, then an insertion
    sort by id within each cell (the order of ``np.lexsort((ids, cell))``).

    Returns (order, cell_start, cell_coord, crowded); with ``crowded`` (a cell holds more
    than ``sort_max`` rows) ``order`` is not sorted by id within cells and
    ``cell_coord`` holds every input row's coordinates in input order instead.
    """
    n = position.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    rel = np.zeros((n, 3), dtype=np.int64)
    lin = np.empty(n, dtype=np.int64)
    cell_start = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        for a in range(dim):
            rel[i, a] = np.int64(np.floor(position[i, a] / cell_size)) - lo[a]
        c = (rel[i, 2] * dims[1] + rel[i, 1]) * dims[0] + rel[i, 0]
        lin[i] = c
        cell_start[c + 1] += 1
    crowded = False
    for c in range(ncell):
        if cell_start[c + 1] > sort_max:
            crowded = True
        cell_start[c + 1] += cell_start[c]
    order = np.empty(n, dtype=np.int64)
    fill = cell_start[:ncell].copy()
    for i in range(n):
        c = lin[i]
        order[fill[c]] = i
        fill[c] += 1
    if crowded:
        return order, cell_start, rel, True
    for c in range(ncell):
        a = cell_start[c]
        b = cell_start[c + 1]
        for k in range(a + 1, b):
            row = order[k]
            key = ids[row]
            m = k - 1
            while m >= a and ids[order[m]] > key:
                order[m + 1] = order[m]
                m -= 1
            order[m + 1] = row
    coord = np.empty((n, 3), dtype=np.int64)
    for k in range(n):
        for a in range(3):
            coord[k, a] = rel[order[k], a]
    return order, cell_start, coord, False


@njit(cache=True, fastmath=False)
def neighbour_counts(targets, pos, cell_coord, cell_start, dims, offsets, cutoff):
    """Number of particles within ``cutoff`` of each target (self excluded)."""
    out = np.zeros(targets.size, dtype=np.int64)
    c2 = cutoff * cutoff
    for t in range(targets.size):
        i = targets[t]
        cnt = 0
        for o in range(offsets.shape[0]):
            cx = cell_coord[i, 0] + offsets[o, 0]
            cy = cell_coord[i, 1] + offsets[o, 1]
            cz = cell_coord[i, 2] + offsets[o, 2]
            if cx < 0 or cy < 0 or cz < 0 or cx >= dims[0] or cy >= dims[1] or cz >= dims[2]:
                continue
            c = (cz * dims[1] + cy) * dims[0] + cx
            for j in range(cell_start[c], cell_start[c + 1]):
                dx = pos[i, 0] - pos[j, 0]
                dy = pos[i, 1] - pos[j, 1]
                dz = pos[i, 2] - pos[j, 2]
                r2 = dx * dx + dy * dy + dz * dz
                if r2 < c2 and j != i:
                    cnt += 1
        out[t] = cnt
    return out


def take_sorted(owned: np.ndarray, ghosts: np.ndarray, order: np.ndarray) -> np.ndarray:
    """``np.concatenate((owned, ghosts))[order]`` without the concatenated copy.

    The grid's ``order`` maps sorted rows to rows of owned-then-ghosts; one pass
    reads each row from whichever array holds it (the same values: a copy).
    """
    a = np.ascontiguousarray(owned)
    b = np.ascontiguousarray(ghosts, dtype=a.dtype)
    if b.shape[1:] != a.shape[1:]:
        raise ValueError(f"owned rows {a.shape[1:]} and ghost rows {b.shape[1:]} differ")
    width = int(np.prod(a.shape[1:], dtype=np.int64))
    if a.dtype == np.bool_:
        out = _take_rows(a.view(np.uint8).reshape(len(a), width),
                         b.view(np.uint8).reshape(len(b), width), order).view(np.bool_)
    else:
        out = _take_rows(a.reshape(len(a), width), b.reshape(len(b), width), order)
    return out.reshape((len(order),) + a.shape[1:])


@njit(cache=True, fastmath=False)
def _take_rows(a, b, order):
    n = a.shape[0]
    out = np.empty((order.size, a.shape[1]), dtype=a.dtype)
    for k in range(order.size):
        o = order[k]
        if o < n:
            for c in range(a.shape[1]):
                out[k, c] = a[o, c]
        else:
            for c in range(a.shape[1]):
                out[k, c] = b[o - n, c]
    return out


def knn_smoothing_length(position: np.ndarray, dim: int, n_neighbours: int) -> np.ndarray:
    """Distance to the n-th nearest neighbour of every point (scipy cKDTree).

    Used to pick or check h from a neighbour number (e.g. ASPH, scene checks).
    """
    from scipy.spatial import cKDTree

    tree = cKDTree(position[:, :dim])
    d, _ = tree.query(position[:, :dim], k=n_neighbours + 1)
    return d[:, -1]


@njit(cache=True, fastmath=False)
def offset_runs(offsets):
    """Group the offsets into runs of consecutive x offsets: (m, 4) rows oy, oz, ox0, ox1.

    A run is a maximal sequence of entries of ``offsets`` with the same (oy, oz)
    and ox increasing by one.  Cells (cx + ox0 .. cx + ox1, cy + oy, cz + oz)
    are consecutive in the linear cell order, so their particles form one
    contiguous block of sorted rows, visited in the same order as cell by cell:
    the loops walk one row range per run instead of one per cell, and clip it
    to the block once instead of bounds-checking every cell.
    """
    m = offsets.shape[0]
    runs = np.empty((m, 4), dtype=np.int64)
    nr = 0
    o = 0
    while o < m:
        oy = offsets[o, 1]
        oz = offsets[o, 2]
        ox0 = offsets[o, 0]
        ox1 = ox0
        while (o + 1 < m and offsets[o + 1, 1] == oy and offsets[o + 1, 2] == oz
               and offsets[o + 1, 0] == ox1 + 1):
            o += 1
            ox1 += 1
        runs[nr, 0] = oy
        runs[nr, 1] = oz
        runs[nr, 2] = ox0
        runs[nr, 3] = ox1
        nr += 1
        o += 1
    return runs[:nr].copy()


@njit(inline="always")
def push_candidate(j, pos, cand_row, cand_pos, nc):
    """Append row j and its coordinates (axis first) to the candidate list; the new count."""
    cand_row[nc] = j
    cand_pos[0, nc] = pos[j, 0]
    cand_pos[1, nc] = pos[j, 1]
    cand_pos[2, nc] = pos[j, 2]
    return nc + 1


@njit(cache=True, fastmath=False, error_model="numpy")
def cell_candidates(cx, cy, cz, pos, cell_start, dims, runs, cand_row, cand_pos):
    """Every row of the neighbour cells of cell (cx, cy, cz), in the loops' order.

    Cells in offset order, rows (ids) ascending within a cell; ``cand_row[:nc]``
    gets the rows and ``cand_pos[:, :nc]`` their coordinates (axis first, so
    that the distance loop reads three contiguous arrays).  Returns nc.  All
    particles of a cell share this list, so it is built once per cell.
    """
    nx = dims[0]
    ny = dims[1]
    nz = dims[2]
    nc = 0
    for r in range(runs.shape[0]):
        y = cy + runs[r, 0]
        z = cz + runs[r, 1]
        if y < 0 or z < 0 or y >= ny or z >= nz:
            continue
        x0 = max(cx + runs[r, 2], 0)
        x1 = min(cx + runs[r, 3], nx - 1)
        if x0 > x1:
            continue
        base = (z * ny + y) * nx
        j0 = cell_start[base + x0]
        j1 = cell_start[base + x1 + 1]
        if nc + (j1 - j0) > cand_row.size:
            raise ValueError("neighbour candidates overflow: repeated cell offsets")
        for j in range(j0, j1):
            nc = push_candidate(j, pos, cand_row, cand_pos, nc)
    return nc


@njit(cache=True, fastmath=False, error_model="numpy")
def cell_targets(t, targets, pos, h, cell_coord, support, box):
    """The targets t .. end - 1 that share target t's cell (targets come in cell order),
    their bounding box ``box`` = (x0, y0, z0, x1, y1, z1) and their largest cutoff^2.

    Returns (end, cut2): :func:`prune_candidates` then drops the candidates that
    no target of the cell can reach.
    """
    i = targets[t]
    c0 = cell_coord[i, 0]
    c1 = cell_coord[i, 1]
    c2 = cell_coord[i, 2]
    for a in range(3):
        box[a] = pos[i, a]
        box[3 + a] = pos[i, a]
    hmax = h[i]
    end = t + 1
    while end < targets.size:
        j = targets[end]
        if cell_coord[j, 0] != c0 or cell_coord[j, 1] != c1 or cell_coord[j, 2] != c2:
            break
        for a in range(3):
            box[a] = min(box[a], pos[j, a])
            box[3 + a] = max(box[3 + a], pos[j, a])
        hmax = max(hmax, h[j])
        end += 1
    return end, (support * hmax) * (support * hmax)


#: :func:`prune_candidates` keeps a candidate whose distance^2 to the targets' box is
#: below cut2 * (1 + PRUNE_MARGIN) (plus the coordinates' rounding): a superset of the
#: rows any target selects, whose r^2 is computed differently
PRUNE_MARGIN = 2.0 ** -20

#: the loops prune a cell's candidates only for at least this many targets in the cell:
#: pruning scans the list once, each target's selection then scans a quarter less, so it
#: pays where many targets share the list (cells_per_cutoff 1: 14-24 in 3D at 60-95
#: neighbours; at cells_per_cutoff 2 and 3, 2-3 and fewer, it made the loops slower)
PRUNE_MIN_TARGETS = 6


@njit(cache=True, fastmath=False, error_model="numpy")
def prune_candidates(nc, cand_row, cand_pos, box, cut2):
    """Keep, in order, the candidates within the cutoff of the box ``box``; returns their
    number.  Branch-free compaction, as in :func:`select_within`.

    Every row that a target inside the box selects (r^2 < cut2) lies within
    sqrt(cut2) of the box, so pruning never changes a selection, only its cost
    (27 cells of the cutoff's size hold 6.4 times the cutoff sphere's volume,
    the points within the cutoff of one cell 4.9 times).
    """
    x0 = box[0]
    y0 = box[1]
    z0 = box[2]
    x1 = box[3]
    y1 = box[4]
    z1 = box[5]
    # the gaps' rounding is below 2^-50 of the coordinates' magnitude
    slack = 2.0 ** -40 * (abs(x0) + abs(x1) + abs(y0) + abs(y1) + abs(z0) + abs(z1))
    lim = cut2 * (1.0 + PRUNE_MARGIN)
    m = 0
    for k in range(nc):
        x = cand_pos[0, k]
        y = cand_pos[1, k]
        z = cand_pos[2, k]
        gx = max(max(x0 - x, x - x1) - slack, 0.0)
        gy = max(max(y0 - y, y - y1) - slack, 0.0)
        gz = max(max(z0 - z, z - z1) - slack, 0.0)
        d2 = gx * gx + gy * gy + gz * gz
        cand_row[m] = cand_row[k]
        cand_pos[0, m] = x
        cand_pos[1, m] = y
        cand_pos[2, m] = z
        m += d2 < lim
    return m


@njit(cache=True, fastmath=False, error_model="numpy")
def select_within(xi, yi, zi, cut2, nc, cand_row, cand_pos, rows, dist2):
    """Candidates with not r^2 >= cut2, in candidate order: ``rows[:m]``, ``dist2[:m]``.

    r^2 = dx*dx + dy*dy + dz*dz with d = x_i - x_j, the loops' exact
    expression.  Branch-free: every candidate is written and kept by advancing
    m, so the unpredictable inside/outside test costs no misprediction.
    """
    return select_within_at(xi, yi, zi, cut2, nc, cand_row, cand_pos, rows, 0, dist2)


@njit(cache=True, fastmath=False, error_model="numpy")
def select_within_at(xi, yi, zi, cut2, nc, cand_row, cand_pos, rows, at, dist2):
    """:func:`select_within` writing the rows to ``rows[at:at + m]`` (which must have room
    for ``nc``; any integer type), the distances to ``dist2[:m]``.  Returns m."""
    # r^2 of every candidate first (a loop the compiler vectorises), then the
    # branch-free compaction
    for k in range(nc):
        dx = xi - cand_pos[0, k]
        dy = yi - cand_pos[1, k]
        dz = zi - cand_pos[2, k]
        dist2[k] = dx * dx + dy * dy + dz * dz
    m = 0
    for k in range(nc):
        r2 = dist2[k]
        rows[at + m] = cand_row[k]
        dist2[m] = r2
        m += not (r2 >= cut2)
    return m


@njit(inline="always")
def square_offsets(m, dx, dy, dz, dist2):
    """dist2[:m] = r^2 of the offsets ``dx[:m]``, ``dy``, ``dz`` with
    :func:`select_within`'s expression (the same bits as when they were selected)."""
    for k in range(m):
        dist2[k] = dx[k] * dx[k] + dy[k] * dy[k] + dz[k] * dz[k]


@njit(cache=True, fastmath=False)
def walk_buffers(npart, offsets):
    """Scratch space of a loop over targets with :func:`neighbours_within`.

    Returns (runs, cand_row, cand_pos, rows, dist2, state); ``state`` caches
    the cell whose candidate list is loaded and its length.
    """
    return (offset_runs(offsets), np.empty(npart, dtype=np.int64), np.empty((3, npart)),
            np.empty(npart, dtype=np.int64), np.empty(npart),
            np.array([-1, -1, -1, 0], dtype=np.int64))


@njit(inline="always")
def neighbours_within(i, radius, pos, cell_coord, cell_start, dims, runs, cand_row, cand_pos,
                      rows, dist2, state):
    """Rows within ``radius`` of sorted row i, in the loops' order: ``rows[:m]``, ``dist2[:m]``.

    The candidate list is rebuilt only when i's cell differs from the last
    target's (targets come in cell order), as the density and force loops do.
    """
    cx = cell_coord[i, 0]
    cy = cell_coord[i, 1]
    cz = cell_coord[i, 2]
    if cx != state[0] or cy != state[1] or cz != state[2]:
        state[3] = cell_candidates(cx, cy, cz, pos, cell_start, dims, runs, cand_row, cand_pos)
        state[0] = cx
        state[1] = cy
        state[2] = cz
    return select_within(pos[i, 0], pos[i, 1], pos[i, 2], radius * radius, state[3], cand_row,
                         cand_pos, rows, dist2)


@njit(inline="always")
def kept_or_within(t, i, radius, pos, cell_coord, cell_start, dims, runs, cand_row, cand_pos,
                   rows, dist2, state, kept_start, kept_rows):
    """Target t's (sorted row i's) rows within ``radius`` into ``rows[:m]``, ``dist2[:m]``:
    the density pass's kept rows when there are any (``kept_start`` not empty; the
    radius must then be the density pass's support), else :func:`neighbours_within`.
    The same rows, order and r^2 bits either way.  Returns m."""
    if kept_start.size == 0:
        return neighbours_within(i, radius, pos, cell_coord, cell_start, dims, runs, cand_row,
                                 cand_pos, rows, dist2, state)
    a = kept_start[t]
    m = kept_start[t + 1] - a
    px = pos[i, 0]
    py = pos[i, 1]
    pz = pos[i, 2]
    for k in range(m):
        j = kept_rows[a + k]
        rows[k] = j
        ju = np.uint64(j)
        dx = px - pos[ju, 0]
        dy = py - pos[ju, 1]
        dz = pz - pos[ju, 2]
        dist2[k] = dx * dx + dy * dy + dz * dz
    return m


# -- walks whose reach varies per target (adaptive h) -----------------------------------
#
# With adaptive h the cells are sized by a typical support, not by the largest one, and each
# target walks the cells its own radius reaches.  The candidates come in ascending sorted
# row, i.e. by global cell (z, y, x) and then id, whatever the reach: a longer walk only adds
# rows, and the rows within a radius keep their relative order.  That order is a function of
# the global cell coordinates and ids only, so sums over it agree on any rank count.

#: a walk selects rows within radius * SELECT_MARGIN: the kernels test q^2 = r^2 / h^2 <
#: support^2, which can hold one rounding beyond r^2 < (support h)^2; the few extra rows
#: at the edge have W = grad W = 0 and add nothing
SELECT_MARGIN = 1.0 + 2.0 ** -30


@njit(cache=True, fastmath=False, error_model="numpy")
def reach_candidates(cx, cy, cz, reach, pos, cell_start, dims, cand_row, cand_pos):
    """Every row of the cells within ``reach`` cells of cell (cx, cy, cz), ascending.

    A cell at offset o is walked when its nearest point can lie within ``reach``
    cells: sum_a max(|o_a| - 1, 0)^2 < reach^2 (for a whole reach k the offsets of
    :func:`neighbour_offsets`).  Returns nc; ``cand_row[:nc]``, ``cand_pos[:, :nc]``
    as in :func:`cell_candidates`.
    """
    nx = dims[0]
    ny = dims[1]
    nz = dims[2]
    k = int(np.ceil(reach))
    r2 = reach * reach
    nc = 0
    for z in range(max(cz - k, 0), min(cz + k, nz - 1) + 1):
        gz = max(abs(z - cz) - 1, 0)
        rz = r2 - gz * gz
        if not rz > 0.0:
            continue
        for y in range(max(cy - k, 0), min(cy + k, ny - 1) + 1):
            gy = max(abs(y - cy) - 1, 0)
            rem = rz - gy * gy
            if not rem > 0.0:
                continue
            # the widest x offset whose gap (|ox| - 1)^2 stays below rem
            w = 1
            while w < k and w * w < rem:
                w += 1
            x0 = max(cx - w, 0)
            x1 = min(cx + w, nx - 1)
            if x0 > x1:
                continue
            base = (z * ny + y) * nx
            j0 = cell_start[base + x0]
            j1 = cell_start[base + x1 + 1]
            for j in range(j0, j1):
                nc = push_candidate(j, pos, cand_row, cand_pos, nc)
    return nc


@njit(cache=True, fastmath=False)
def reach_buffers(npart):
    """Scratch space of a loop over targets with :func:`neighbours_reaching`.

    Returns (cand_row, cand_pos, rows, dist2, state, reach): ``state`` caches the
    cell whose candidates are loaded and their number, ``reach[0]`` their reach in cells.
    """
    return (np.empty(npart, dtype=np.int64), np.empty((3, npart)),
            np.empty(npart, dtype=np.int64), np.empty(npart),
            np.array([-1, -1, -1, 0], dtype=np.int64), np.zeros(1))


@njit(inline="always")
def neighbours_reaching(i, radius, cell_size, pos, cell_coord, cell_start, dims, cand_row,
                        cand_pos, rows, dist2, state, reach):
    """Rows within ``radius`` of sorted row i, ascending: ``rows[:m]``, ``dist2[:m]``.

    The cells walked are those ``radius`` reaches from i's cell; the candidates are
    rebuilt only when i's cell differs from the last target's or needs a longer reach
    than the loaded one (a longer list is a superset in the same order, so the rows
    selected do not depend on which targets came before).
    """
    cx = cell_coord[i, 0]
    cy = cell_coord[i, 1]
    cz = cell_coord[i, 2]
    need = radius / cell_size
    if cx != state[0] or cy != state[1] or cz != state[2] or need > reach[0]:
        state[3] = reach_candidates(cx, cy, cz, need, pos, cell_start, dims, cand_row,
                                    cand_pos)
        state[0] = cx
        state[1] = cy
        state[2] = cz
        reach[0] = need
    return select_within(pos[i, 0], pos[i, 1], pos[i, 2], radius * radius, state[3], cand_row,
                         cand_pos, rows, dist2)


@njit(cache=True, fastmath=False, error_model="numpy")
def scatter_neighbours(target_of_row, radius, walk, cell_size, pos, cell_coord, cell_start, dims):
    """The pairs a target's own walk misses: rows whose larger radius reaches it.

    Target t (``target_of_row[b] = t`` for its sorted row b, -1 for rows that are not
    targets) walks ``walk[b]``; this finds the rows a with walk_b <= r_ab < radius_a
    (r^2 >= walk_b^2 and r^2 < radius_a^2 with the expressions of
    :func:`select_within`), so that with walk_b >= radius_b the target's walk and
    this list together hold every row with r_ab < max(radius_a, radius_b), each once.
    Only rows whose radius exceeds the shortest walk are walked here.  Returns CSR
    arrays (start, rows, dist2): target t's rows are rows[start[t]:start[t + 1]],
    ascending.
    """
    npart = pos.shape[0]
    ntarget = 0
    rmin = np.inf
    for b in range(npart):
        if target_of_row[b] >= 0:
            ntarget = max(ntarget, target_of_row[b] + 1)
            rmin = min(rmin, walk[b])
    cand_row, cand_pos, rows, dist2, state, reach = reach_buffers(npart)
    cap = 1024
    pt = np.empty(cap, dtype=np.int64)
    pa = np.empty(cap, dtype=np.int64)
    pd = np.empty(cap)
    n = 0
    for a in range(npart):
        if not radius[a] > rmin:
            continue   # every target's walk reaches as far: a reaches nobody beyond it
        m = neighbours_reaching(a, radius[a], cell_size, pos, cell_coord, cell_start, dims,
                                cand_row, cand_pos, rows, dist2, state, reach)
        for k in range(m):
            b = rows[k]
            t = target_of_row[b]
            if t < 0:
                continue
            wb = walk[b]
            if dist2[k] < wb * wb:
                continue   # b's own walk finds a
            if n == cap:
                cap *= 2
                pt2 = np.empty(cap, dtype=np.int64)
                pa2 = np.empty(cap, dtype=np.int64)
                pd2 = np.empty(cap)
                pt2[:n] = pt[:n]
                pa2[:n] = pa[:n]
                pd2[:n] = pd[:n]
                pt = pt2
                pa = pa2
                pd = pd2
            pt[n] = t
            pa[n] = a
            pd[n] = dist2[k]
            n += 1
    # a stable counting sort by target: a ascends within each target, as walked
    start = np.zeros(ntarget + 1, dtype=np.int64)
    for e in range(n):
        start[pt[e] + 1] += 1
    for t in range(ntarget):
        start[t + 1] += start[t]
    fill = start[:ntarget].copy()
    out_rows = np.empty(n, dtype=np.int64)
    out_d2 = np.empty(n)
    for e in range(n):
        t = pt[e]
        out_rows[fill[t]] = pa[e]
        out_d2[fill[t]] = pd[e]
        fill[t] += 1
    return start, out_rows, out_d2


@njit(inline="always")
def merge_scatter(m, rows, dist2, lo, hi, sc_rows, sc_d2):
    """Merge the ascending ``sc_rows[lo:hi]`` into the ascending ``rows[:m]`` in place.

    Returns the new length; the two lists hold different rows, and the buffers
    (one per row of the set) have room for both.
    """
    k = m + (hi - lo) - 1
    a = m - 1
    b = hi - 1
    while b >= lo:
        if a >= 0 and rows[a] > sc_rows[b]:
            rows[k] = rows[a]
            dist2[k] = dist2[a]
            a -= 1
        else:
            rows[k] = sc_rows[b]
            dist2[k] = sc_d2[b]
            b -= 1
        k -= 1
    return m + (hi - lo)


#: support_histogram's bins span supports of 2^-HISTOGRAM_OCTAVES .. 2^HISTOGRAM_OCTAVES
HISTOGRAM_OCTAVES = 128


@njit(cache=True, fastmath=False, error_model="numpy")
def support_histogram(h, pos, support, dim, per_octave):
    """Counts of the supports ``support * h`` in bins of 1/per_octave octave, and extremes.

    Bin b holds supports in [2^(b/p - O), 2^((b + 1)/p - O)) (p = per_octave, O =
    HISTOGRAM_OCTAVES; outliers in the end bins).  ``extremes`` is (-max support,
    min x, -max x, min y, -max y, ...) over the first ``dim`` axes, for one
    element-wise minimum over the ranks (+inf where there are no particles).
    """
    nb = 2 * HISTOGRAM_OCTAVES * per_octave
    counts = np.zeros(nb)
    ext = np.full(1 + 2 * dim, np.inf)
    for i in range(h.size):
        s = support * h[i]
        b = int(min(max(np.floor(np.log2(s) * per_octave) + nb // 2, 0.0), nb - 1.0)) \
            if s > 0.0 else 0
        counts[b] += 1.0
        ext[0] = min(ext[0], -s)
        for a in range(dim):
            ext[1 + 2 * a] = min(ext[1 + 2 * a], pos[i, a])
            ext[2 + 2 * a] = min(ext[2 + 2 * a], -pos[i, a])
    return counts, ext


@njit(cache=True, fastmath=False)
def median_bin_edge(counts, per_octave):
    """The upper edge of the bin of :func:`support_histogram` that holds the median."""
    nb = counts.size
    total = 0.0
    for b in range(nb):
        total += counts[b]
    acc = 0.0
    for b in range(nb):
        acc += counts[b]
        if acc >= 0.5 * total:
            return 2.0 ** ((b + 1 - nb // 2) / per_octave)
    return 2.0 ** ((nb // 2) / per_octave)
