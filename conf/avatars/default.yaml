# anny bodies: mostly adults of varied height and build, a few children (basketball default).
adult_age_years: [18.0, 75.0]
child_age_years: [6.0, 17.0]
child_fraction: 0.1
female_fraction: 0.5
height_variety: 1.0        # 1 = anny's height spread at that age, 0 = mean height
weight_range: [0.3, 0.8]   # anny phenotype units in [0, 1]
muscle_range: [0.3, 0.8]
proportions_range: [0.3, 0.7]
