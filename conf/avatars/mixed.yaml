# Children to elders in equal measure (e.g. a public-space or surveillance scene). Over the
# generated defaults (conf/defaults/avatars.yaml: sim.avatars.AvatarConfig).
adult_age_years: [18.0, 90.0]
child_age_years: [4.0, 17.0]
child_fraction: 0.4
weight_range: [0.1, 0.9]
muscle_range: [0.1, 0.9]
proportions_range: [0.2, 0.8]
