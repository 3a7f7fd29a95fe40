"""HIRO's maze structures and the cell-to-world rule.

Transcribed from the official HIRO code (tensorflow/models research/efficient-hrl,
``environments/maze_env_utils.py::construct_maze``).

Cell ``(i, j)`` (row ``i``, column ``j``) has its centre at
``(x, y) = (j * S - torso_x, i * S - torso_y)`` with ``(torso_x, torso_y) = (j_r * S, i_r * S)``
for the robot cell ``(i_r, j_r)``: the robot always starts at the world origin, the column index
grows with +x and the row index with +y.
"""

from __future__ import annotations

from collections.abc import Sequence

# Cell codes (TF ``maze_env_utils``).
FREE = 0
WALL = 1
ROBOT = "r"
CHASM = -1
MOVE_X = 11
MOVE_Y = 12
MOVE_Z = 13
MOVE_XY = 14
MOVE_XZ = 15
MOVE_YZ = 16
MOVE_XYZ = 17
MOVE_SPIN_XY = 18

MOVABLE = (MOVE_X, MOVE_Y, MOVE_Z, MOVE_XY, MOVE_XZ, MOVE_YZ, MOVE_XYZ, MOVE_SPIN_XY)

#: Ant maze cell size (``maze_size_scaling``) and wall height factor (``maze_height``).
CELL_SIZE = 8.0
MAZE_HEIGHT = 0.5

Structure = Sequence[Sequence[object]]

R = ROBOT

#: AntMaze: a U-shaped corridor of width 8; free interior x, y in [-4, 20], wall [-4, 12] x [4, 12].
MAZE: tuple[tuple[object, ...], ...] = (
    (1, 1, 1, 1, 1),
    (1, R, 0, 0, 1),
    (1, 1, 1, 0, 1),
    (1, 0, 0, 0, 1),
    (1, 1, 1, 1, 1),
)

#: AntPush: a movable XY block at (0, 8) must be pushed right into (8, 8).
PUSH: tuple[tuple[object, ...], ...] = (
    (1, 1, 1, 1, 1),
    (1, 0, R, 1, 1),
    (1, 0, MOVE_XY, 0, 1),
    (1, 1, 0, 1, 1),
    (1, 1, 1, 1, 1),
)

#: AntFall: raised maze; the YZ block at (8, 8) must be pushed into the chasm cell (8, 16).
FALL: tuple[tuple[object, ...], ...] = (
    (1, 1, 1, 1),
    (1, R, 0, 1),
    (1, 0, MOVE_YZ, 1),
    (1, CHASM, CHASM, 1),
    (1, 0, 0, 1),
    (1, 1, 1, 1),
)

STRUCTURES = {"Maze": MAZE, "Push": PUSH, "Fall": FALL}


def can_move_x(code: object) -> bool:
    return code in (MOVE_X, MOVE_XY, MOVE_XZ, MOVE_XYZ, MOVE_SPIN_XY)


def can_move_y(code: object) -> bool:
    return code in (MOVE_Y, MOVE_XY, MOVE_YZ, MOVE_XYZ, MOVE_SPIN_XY)


def can_move_z(code: object) -> bool:
    return code in (MOVE_Z, MOVE_XZ, MOVE_YZ, MOVE_XYZ)


def can_spin(code: object) -> bool:
    return code == MOVE_SPIN_XY


def is_movable(code: object) -> bool:
    return code in MOVABLE


def is_elevated(structure: Structure) -> bool:
    """A maze is raised on platforms when it contains a chasm cell."""
    return any(code == CHASM for row in structure for code in row)


def find_robot(structure: Structure) -> tuple[int, int]:
    """(row, column) of the ``'r'`` cell."""
    for i, row in enumerate(structure):
        for j, code in enumerate(row):
            if code == ROBOT:
                return i, j
    raise ValueError("maze structure has no 'r' (robot start) cell")


def cell_center(i: int, j: int, structure: Structure, cell_size: float = CELL_SIZE) -> tuple[float, float]:
    """World (x, y) of the centre of cell (row ``i``, column ``j``); the robot cell is the origin."""
    i_r, j_r = find_robot(structure)
    return (j - j_r) * cell_size, (i - i_r) * cell_size


def xy_to_cell(x: float, y: float, structure: Structure, cell_size: float = CELL_SIZE) -> tuple[int, int]:
    """(row, column) of the cell containing world point (x, y) (may lie outside the grid)."""
    i_r, j_r = find_robot(structure)
    return round(y / cell_size) + i_r, round(x / cell_size) + j_r


def cells(structure: Structure, code_test) -> list[tuple[int, int]]:
    return [(i, j) for i, row in enumerate(structure) for j, code in enumerate(row) if code_test(code)]


def cell_rects(structure: Structure, code_test, cell_size: float = CELL_SIZE) -> list[tuple[float, float, float, float]]:
    """(x_min, y_min, x_max, y_max) of every cell whose code passes ``code_test``."""
    h = 0.5 * cell_size
    out = []
    for i, j in cells(structure, code_test):
        x, y = cell_center(i, j, structure, cell_size)
        out.append((x - h, y - h, x + h, y + h))
    return out


def wall_rects(structure: Structure, cell_size: float = CELL_SIZE) -> list[tuple[float, float, float, float]]:
    """Fixed walls (code 1), one rectangle per cell, in world coordinates."""
    return cell_rects(structure, lambda c: c == WALL, cell_size)


def merged_wall_rects(
    structure: Structure, cell_size: float = CELL_SIZE, along: str = "rows"
) -> list[tuple[float, float, float, float]]:
    """Fixed walls merged into maximal runs of wall cells along each row (``along="rows"``, runs in x)
    or each column (``along="cols"``, runs in y): the same union, fewer rectangles, and no seam between
    two adjacent wall cells of the same row / column.

    A point moving along x at height y enters the wall union exactly when it crosses the open y-span
    of a column run, and a point moving along y when it crosses the open x-span of a row run, so the
    point maze tests x moves against the column runs and y moves against the row runs.
    """
    if along not in ("rows", "cols"):
        raise ValueError(f"along must be 'rows' or 'cols', got {along!r}")
    i_r, j_r = find_robot(structure)
    h = 0.5 * cell_size
    n_rows, n_cols = len(structure), max(len(row) for row in structure)

    def is_wall(i: int, j: int) -> bool:
        return j < len(structure[i]) and structure[i][j] == WALL

    out = []
    outer, inner = (n_rows, n_cols) if along == "rows" else (n_cols, n_rows)
    for a in range(outer):
        b = 0
        while b < inner:
            ij = (a, b) if along == "rows" else (b, a)
            if is_wall(*ij):
                k = b
                while k + 1 < inner and is_wall(*((a, k + 1) if along == "rows" else (k + 1, a))):
                    k += 1
                if along == "rows":
                    y = (a - i_r) * cell_size
                    out.append(((b - j_r) * cell_size - h, y - h, (k - j_r) * cell_size + h, y + h))
                else:
                    x = (a - j_r) * cell_size
                    out.append((x - h, (b - i_r) * cell_size - h, x + h, (k - i_r) * cell_size + h))
                b = k + 1
            else:
                b += 1
    return out
