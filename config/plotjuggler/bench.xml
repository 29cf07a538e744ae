<?xml version='1.0' encoding='UTF-8'?>
<root>
 <tabbed_widget name="Main Window" parent="main_window">
 <Tab containers="1" tab_name="clutch bench">
  <Container>
   <DockSplitter orientation="-" sizes="0.166667;0.166667;0.166667;0.166667;0.166667;0.166667" count="6">
    <DockArea name="shaft speeds [rad/s]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range right="1" left="0" bottom="0" top="1"/>
      <limitY/>
      <curve name="/bench/truth/joint_states/motor/velocity" color="#1f77b4"/>
      <curve name="/bench/truth/joint_states/input_shaft/velocity" color="#ff7f0e"/>
      <curve name="/bench/truth/joint_states/output_shaft/velocity" color="#2ca02c"/>
      <curve name="/bench/truth/joint_states/brake/velocity" color="#d62728"/>
      <curve name="/bench/sensors/torque_speed/input/input_shaft/velocity" color="#9467bd"/>
      <curve name="/bench/sensors/torque_speed/output/output_shaft/velocity" color="#8c564b"/>
     </plot>
    </DockArea>
    <DockArea name="slip speed per pack [rad/s]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range right="1" left="0" bottom="0" top="1"/>
      <limitY/>
      <curve name="/bench/truth/joint_states/k1/velocity" color="#1f77b4"/>
      <curve name="/bench/truth/joint_states/k2/velocity" color="#ff7f0e"/>
     </plot>
    </DockArea>
    <DockArea name="friction torque per pack, shaft torques [N·m]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range right="1" left="0" bottom="0" top="1"/>
      <limitY/>
      <curve name="/bench/truth/joint_states/k1/effort" color="#1f77b4"/>
      <curve name="/bench/truth/joint_states/k2/effort" color="#ff7f0e"/>
      <curve name="/bench/sensors/torque_speed/input/input_shaft/effort" color="#2ca02c"/>
      <curve name="/bench/sensors/torque_speed/output/output_shaft/effort" color="#d62728"/>
     </plot>
    </DockArea>
    <DockArea name="piston pressure [Pa]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range right="1" left="0" bottom="0" top="1"/>
      <limitY/>
      <curve name="/bench/truth/pressure/k1/fluid_pressure" color="#1f77b4"/>
      <curve name="/bench/sensors/pressure/k1/fluid_pressure" color="#ff7f0e"/>
      <curve name="/bench/truth/pressure/k2/fluid_pressure" color="#2ca02c"/>
      <curve name="/bench/sensors/pressure/k2/fluid_pressure" color="#d62728"/>
     </plot>
    </DockArea>
    <DockArea name="valve command [0..1]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range right="1" left="0" bottom="0" top="1"/>
      <limitY/>
      <curve name="/bench/valve/k1/command/data" color="#1f77b4"/>
      <curve name="/bench/valve/k2/command/data" color="#ff7f0e"/>
     </plot>
    </DockArea>
    <DockArea name="plate temperature [°C]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range right="1" left="0" bottom="0" top="1"/>
      <limitY/>
      <curve name="/bench/truth/temperature/k1/temperature" color="#1f77b4"/>
      <curve name="/bench/sensors/temperature/k1/temperature" color="#ff7f0e"/>
      <curve name="/bench/truth/temperature/k2/temperature" color="#2ca02c"/>
      <curve name="/bench/sensors/temperature/k2/temperature" color="#d62728"/>
     </plot>
    </DockArea>
   </DockSplitter>
  </Container>
 </Tab>
 <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <previouslyLoaded_Datafiles/>
 <previouslyLoaded_Streamer name="ROS2 Topic Subscriber"/>
 <customMathEquations/>
 <snippets/>
</root>
