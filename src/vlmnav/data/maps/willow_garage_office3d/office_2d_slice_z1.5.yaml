# occupied if voxel centred at z=1.45 or 1.55 m is occupied (interior windows open)
image: office_2d_slice_z1.5.png
resolution: 0.1
origin: [-0.600, -5.900, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
