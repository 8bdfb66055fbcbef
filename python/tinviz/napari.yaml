# npe2 manifest: napari finds it through the entry point in pyproject.toml
# ([project.entry-points."napari.manifest"]).
name: tinviz
display_name: tinviz
contributions:
  commands:
    - id: tinviz.render_widget
      python_name: tinviz.napari_widget:TinvizWidget
      title: tinviz renderer
  widgets:
    - command: tinviz.render_widget
      display_name: tinviz renderer
