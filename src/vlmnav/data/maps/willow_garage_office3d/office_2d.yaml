# occupied if any voxel centred in z=[1.0, 2.0] m is occupied (primary)
image: office_2d.png
resolution: 0.1
origin: [-0.600, -5.900, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
