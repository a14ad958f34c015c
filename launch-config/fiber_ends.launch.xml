<!-- Starts the fiber-ends node with the documented default parameters.
     ros2 launch launch-config/fiber_ends.launch.xml [params_file:=my.params.yaml] [image_topic:=/cam1/image]
     The fiber-ends binary must be on PATH (cargo install --path .). -->
<launch>
  <arg name="params_file" default="$(dirname)/fiber_ends.params.yaml"/>
  <arg name="image_topic" default="/camera/image_raw"/>
  <arg name="node_name" default="fiber_ends"/>
  <executable
      cmd="fiber-ends node --ros-args -r __node:=$(var node_name) --params-file $(var params_file) -r /camera/image_raw:=$(var image_topic)"
      name="$(var node_name)"
      output="screen"/>
</launch>
