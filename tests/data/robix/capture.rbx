# A capture, as the command layer would write it by hand: d5 goes to the
# graveyard, then the e4 piece goes to d5. Servo 5 is the gripper.
macro open
  move 5 to -700
  pause 2
end
macro close
  move 5 to 500
  pause 2
end
maxspd all 60; accdec all 8
minpos 5 -1400; maxpos 5 1400
open
move 1 to 120, 2 to 640, 3 to 300, 4 to 600
pause 0
move 4 to -200
pause 0
close
move 4 to 600
pause 0
move 1 to -900, 2 to 80, 3 to 1000
pause 0
open
move 1 to 180, 2 to 600, 3 to 320
pause 0
move 4 to -240
pause 0
close
move 4 to 600
pause 0
move 1 to 120, 2 to 640, 3 to 300
move 4 to -200
pause 0
open
move 4 to 600
pause 0
