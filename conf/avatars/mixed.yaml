# Children to elders in equal measure (e.g. a public-space or surveillance scene).
adult_age_years: [18.0, 90.0]
child_age_years: [4.0, 17.0]
child_fraction: 0.4
female_fraction: 0.5
height_variety: 1.0
weight_range: [0.1, 0.9]
muscle_range: [0.1, 0.9]
proportions_range: [0.2, 0.8]
skin_tones: [[0.96, 0.8, 0.69], [0.88, 0.67, 0.52], [0.76, 0.57, 0.42], [0.55, 0.38, 0.26], [0.36, 0.24,
    0.16]]
