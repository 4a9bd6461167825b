# Camera images (pyrender offscreen), over the generated defaults (conf/defaults/render.yaml:
# sim.render.RenderConfig). enabled=false writes no images (labels are unaffected).
scale: 0.25
