"""Small hand-made maps shared by the perception and candidate tests (0.1 m cells)."""

import numpy as np

from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D


def corridor(east_open=True, speck=None, n_x=200, n_y=100):
    """A 2 m corridor along x (cells y 40..59), walled north/south and west, unknown beyond its
    east end at x = 150. ``speck`` puts one occupied cell at (149, speck)."""
    s = np.full((n_x, n_y), UNKNOWN, np.uint8)
    s[10:150, 40:60] = FREE
    s[9:151, 39] = s[9:151, 60] = OCCUPIED
    s[9, 39:61] = OCCUPIED
    if not east_open:
        s[150, 39:61] = OCCUPIED
    if speck is not None:
        s[149, speck] = OCCUPIED
    return Grid2D(s, 0.1)


def twin_corridors():
    """Two parallel corridors (y 40..54 and 57..71) separated by a 0.2 m wall, joined by a hall at
    their west ends (x 10..19), both open to unknown at x = 150."""
    s = np.full((200, 100), UNKNOWN, np.uint8)
    s[10:150, 40:72] = FREE
    s[20:151, 55:57] = OCCUPIED  # the separating wall, from the hall to the open end
    s[9:151, 39] = s[9:151, 72] = OCCUPIED
    s[9, 39:73] = OCCUPIED
    return Grid2D(s, 0.1)
