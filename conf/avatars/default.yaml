# anny bodies: mostly adults of varied height and build, a few children (basketball default).
adult_age_years: [18.0, 75.0]
child_age_years: [6.0, 17.0]
child_fraction: 0.1
female_fraction: 0.5
height_variety: 1.0
weight_range: [0.3, 0.8]
muscle_range: [0.3, 0.8]
proportions_range: [0.3, 0.7]
skin_tones: [[0.96, 0.8, 0.69], [0.88, 0.67, 0.52], [0.76, 0.57, 0.42], [0.55, 0.38, 0.26], [0.36, 0.24,
    0.16]]
