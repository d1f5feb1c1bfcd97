% The MEX function of the generated HCCI solver (nmpcgen generate --mex) under Octave.
%
% test_octave_mex(mex_dir, c_sqp, c_rti, cycles): the closed loop of tests/bench/loop_driver.c (the network
% as the plant, the driver's uniform measurement noise from its LCG with seed 1, IMEP reference
% alternating 2.5 / 4.5 bar every 50 cycles) run through hcci_nmpc, SQP and RTI; every control and status
% must equal the C driver's (files c_sqp, c_rti written with LOOP_DRIVER_CONTROLS) bit for bit. Then the
% argument checks: each bad call must raise its exact message.
function test_octave_mex(mex_dir, c_sqp, c_rti, cycles)
  addpath(mex_dir);
  f = @hcci_nmpc;
  info = f('info');
  assert(info.N == 3 && info.NX == 8 && info.NU == 3 && info.NY == 4 && info.NV == 5 && info.NG == 7);
  assert(strcmp(info.name, 'hcci_nmpc') && strcmp(info.output_names{1}, 'imep') && strcmp(info.row_names{6}, 'y_nox'));
  loop_against(f, c_sqp, 0, cycles);
  loop_against(f, c_rti, 1, cycles);
  check_errors(f);
  check_api(f);
  printf('PASS\n');
end

function loop_against(f, c_file, rti, cycles)
  fid = fopen(c_file, 'r');
  assert(fid >= 0, ['cannot read ' c_file]);
  c = fscanf(fid, '%f', [4, Inf])';  % strtod: a 17-digit number reads back as the C double
  fclose(fid);
  assert(size(c, 1) == cycles, sprintf('%s: %d rows, expected %d', c_file, size(c, 1), cycles));

  f('init');
  f('set_option', 'rti', rti);
  [plant_x, plant_y_prev] = f('observer_state');  % model_init, as the C driver's plant
  u = [double(single(0.7)); double(single(0.3)); 220];  % {0.7f, 0.3f, 220}
  range = [5; 17; 500; 15];
  noise = 1;
  y = zeros(4, 1);
  mine = zeros(cycles, 4);
  for k = 0:cycles - 1
    v = f('network_input', u, plant_y_prev);
    [plant_x, yy] = f('step', plant_x, v);
    plant_y_prev = yy;
    for i = 1:4
      noise = mod(noise * 1664525 + 1013904223, 2^32);  % exact in double: below 2^53
      y(i) = yy(i) + 0.01 * range(i) * (floor(noise / 256) / 16777216.0 - 0.5) * 3.46;
    end
    f('observe', u, y);
    [x, y_prev] = f('observer_state');
    p = f('problem');
    ref = p.y_ref(1, :)';
    if mod(floor(k / 50), 2)
      ref(1) = 4.5;
    else
      ref(1) = 2.5;
    end
    if rti
      f('set_initial_state', x, y_prev, u);
      f('set_reference', ref);
      [u, status, st] = f('feedback');
    else
      [u, status, st] = f('solve', x, y_prev, u, ref);
    end
    assert(strcmp(status, st.status_string));
    mine(k + 1, :) = [u' st.status];
    if rti
      f('prepare');
    end
  end
  bad = find(any(mine ~= c, 2));
  if ~isempty(bad)
    k = bad(1);
    error('rti=%d: %d of %d cycles differ from the C driver; first cycle %d: MEX %s, C %s', rti, numel(bad), cycles, ...
          k - 1, mat2str(mine(k, :), 17), mat2str(c(k, :), 17));
  end
  spread = max(mine(:, 1:3)) - min(mine(:, 1:3));
  assert(spread(1) > 0.1 && spread(3) > 5, sprintf('the controls hardly moved: %s', mat2str(spread)));
  printf('rti=%d: %d cycles, every control and status equal to the C driver''s bit for bit; SUCCESS in %d; input ranges %s\n', ...
         rti, cycles, sum(mine(:, 4) == 0), mat2str(spread, 3));
end

function expect_error(fn, message)
  try
    fn();
  catch err
    assert(strcmp(err.message, message), sprintf('error "%s", expected "%s"', err.message, message));
    return;
  end
  error('no error, expected "%s"', message);
end

function check_errors(f)
  x = zeros(8, 1); y = zeros(4, 1); u = zeros(3, 1);
  expect_error(@() f('solve', zeros(3, 1), y, u, y), "hcci_nmpc: 'solve': x must be a vector of 8 elements, got 3x1 double");
  expect_error(@() f('solve', x, y, u), "hcci_nmpc: 'solve': takes no arguments (the state and references set before) or x, y_prev, u_prev, y_ref");
  expect_error(@() f('solve', x, y, single(u), y), "hcci_nmpc: 'solve': u_prev must be a real, full double array, got 3x1 single");
  expect_error(@() f('solve', x, y, u, zeros(3, 4)), "hcci_nmpc: 'solve': y_ref must be a vector of 4 elements or a 4x4 matrix, got 3x4 double");
  expect_error(@() f('step', x, zeros(2, 2)), "hcci_nmpc: 'step': v must be a vector of 5 elements, got 2x2 double");
  expect_error(@() f('set_output_weight', 5, 1), "hcci_nmpc: 'set_output_weight': output must be an integer in 1..4 or a name, got 5");
  expect_error(@() f('set_row_bounds', 'nox', 0, 1), "hcci_nmpc: 'set_row_bounds': row: unknown name 'nox'");
  expect_error(@() f('set_row_bounds', 'y_nox', 2, 1), "hcci_nmpc: 'set_row_bounds': lower, upper: lower 2 > upper 1");
  expect_error(@() f('set_option', 'rtii', 1), "hcci_nmpc: 'set_option': name: unknown option 'rtii'");
  expect_error(@() f('set_option', 'max_sqp_iterations', 2.5), "hcci_nmpc: 'set_option': value: option max_sqp_iterations takes an integer, got 2.5");
  expect_error(@() f('set_reference', y, 4), "hcci_nmpc: 'set_reference': stage must be an integer in 0..3, got 4");
  expect_error(@() f('observe', u), "hcci_nmpc: 'observe': expected 2 arguments after the command, got 1; usage: y_predicted = f('observe', u_applied, y_measured)");
  expect_error(@() f('fly'), "hcci_nmpc: 'fly': unknown command; valid: init, info, problem, solve, prepare, feedback, control, plan, stats, set_initial_state, set_reference, set_input_reference, set_output_weight, set_input_weight, set_row_bounds, set_option, observer_init, observe, observer_state, network_input, step, step_jac");
  expect_error(@() f(3), "hcci_nmpc: '?': the first argument must be a command: 'solve', 'feedback', 'prepare', 'control', 'plan', 'stats', 'info', 'problem', 'init', 'set_*', 'observe', 'step', ...");
  printf('errors: 14 bad calls, each with its message\n');
end

function check_api(f)
  f('init');
  f('set_output_weight', 'ca50', 0.25);
  f('set_input_weight', 3, 0.5, 0.75);
  f('set_row_bounds', 'y_nox', 0, 250);
  f('set_option', 'max_sqp_iterations', 5);
  f('set_option', 'rti_preparation_iterations', 1);
  p = f('problem');
  assert(p.w_y(2) == 0.25 && p.w_u(3) == 0.5 && p.w_du(3) == 0.75 && p.g_upper(6) == 250 && p.options.max_sqp_iterations == 5);
  assert(p.options.rti_preparation_iterations == 1 && p.options.rti_input_step_limit == 0.25);
  f('init');
  p = f('problem');
  assert(p.w_y(2) ~= 0.25 && p.options.max_sqp_iterations == 3 && p.options.rti_preparation_iterations == 2);
  % per-stage references: row k+1 is stage k
  R = repmat(p.y_ref(1, :), 4, 1);
  R(4, 1) = 3.25;
  f('set_reference', R);
  p = f('problem');
  assert(p.y_ref(4, 1) == 3.25 && p.y_ref(1, 1) ~= 3.25);
  [x, y_prev] = f('observer_state');
  [u, status, st] = f('solve', x, y_prev, p.u_ref, p.y_ref(1, :)');
  [pu, py, px] = f('plan');
  assert(isequal(size(pu), [3 3]) && isequal(size(py), [3 4]) && isequal(size(px), [4 8]) && isequal(pu(1, :)', u));
  assert(isequal(f('control'), u) && st.sqp_iterations >= 1 && strcmp(f('stats').status_string, status));
  % step_jac: the values of step and D against central differences
  v = f('network_input', u, y_prev);
  [xn, y] = f('step', x, v);
  [xn2, y2, A, B, C, D] = f('step_jac', x, v);
  assert(isequal(xn, xn2) && isequal(y, y2) && isequal(size(A), [8 8]) && isequal(size(B), [8 5]) && isequal(size(D), [4 5]));
  e = 1e-6; dv = zeros(5, 1); dv(3) = e;
  [~, yp] = f('step', x, v + dv);
  [~, ym] = f('step', x, v - dv);
  assert(max(abs((yp - ym) / (2 * e) - D(:, 3))) < 1e-5 * max(1, max(abs(D(:, 3)))));
  printf('API: problem data, setters, per-stage references, plan, stats, step/step_jac: OK\n');
end
